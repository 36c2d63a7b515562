"""`takeapart tasks`: the task plan T = {T_j} for the current scene, per robot.

Until the perception pipeline (issue 7) feeds it, the scene state is the cell's component
model seen as detections, optionally with Gaussian position noise (`--noise-mm`, seeded) to
show how a noisy scan changes the ordering. Each robot starts from its end effector at its
observation pose, where the paper's robots are when a scan is planned.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from takeapart.commands.options import check_number, seed_option
from takeapart.fileio import to_json


def cell_detections(cell, rng: np.random.Generator, noise_m: float = 0.0):
    from takeapart.perception.detection import Detection

    out = []
    for c in cell.components:
        T = c.T_world_part.copy()
        if noise_m > 0:
            T[:3, 3] += rng.normal(0.0, noise_m, 3)
        out.append(Detection(c.label, T, 1.0, "cell-model", c.id, tuple(c.size.tolist())))
    return out


def robot_capabilities(cell):
    from takeapart.planning.reachable import reach_predicate
    from takeapart.tasks.allocation import RobotCapability

    places = {label: d.center for label, d in cell.dropoffs.items()}
    caps = []
    for r in cell.robots:  # as the loop: a task only to a robot that reaches part and drop-off
        q = r.observation if r.observation is not None else r.home
        caps.append(RobotCapability.from_pose(
            r.name, {r.tool.name}, r.kinematics.fk(q), reach_predicate(r), places
        ))  # fmt: skip
    return caps


def register(app: typer.Typer) -> None:
    @app.command("tasks")
    def tasks_cmd(
        config: Annotated[Path | None, typer.Option("--config", help="cell YAML")] = None,
        table: Annotated[Path | None, typer.Option("--table", help="lookup-table YAML")] = None,
        seed: Annotated[int, seed_option()] = 0,
        noise_mm: Annotated[
            float, typer.Option("--noise-mm", help="detection noise, std in mm (>= 0)")
        ] = 0.0,
        json_out: Annotated[bool, typer.Option("--json")] = False,
    ) -> None:
        """The task plan per robot: priority, tool and travel cost of each task."""
        check_number("--noise-mm", noise_mm)
        from takeapart.tasks.lookup import LookupTable
        from takeapart.tasks.planner import plan_tasks
        from takeapart.world.cell import Cell

        cell = Cell.load(config)
        tools = {r.tool.name for r in cell.robots}
        lt = LookupTable.load(table, known_tools=tools) if table else LookupTable.default()
        rng = np.random.default_rng(seed)
        dets = cell_detections(cell, rng, noise_mm / 1000.0)
        plan = plan_tasks(dets, robot_capabilities(cell), lt)
        out = plan.to_dict()
        out["seed"] = seed
        out["source"] = "cell model" + (f" + {noise_mm} mm noise" if noise_mm else "")
        if json_out:
            sys.stdout.write(to_json(out) + "\n")
            return
        from rich.console import Console
        from rich.table import Table

        con = Console()
        for robot, items in out["plan"].items():
            t = Table("#", "id", "label", "priority", "tool", "cost_m", title=f"robot {robot}")
            for i, it in enumerate(items, 1):
                t.add_row(
                    str(i),
                    it["id"],
                    it["label"],
                    str(it["priority"]),
                    it["tool"],
                    f"{it['cost_m']:.3f}",
                )
            con.print(t)
        for u in out["unassigned"]:
            con.print(f"[yellow]unassigned[/yellow] {u['id']}: {u['reason']}")
        for s in out.get("skipped", []):
            con.print(f"[yellow]skipped[/yellow] {s}")
