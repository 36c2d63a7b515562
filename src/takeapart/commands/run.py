"""`takeapart run`: the main job, closed-loop dual-arm disassembly of the default pack
(case study III) in the simulated cell."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from takeapart.errors import UserError
from takeapart.fileio import atomic_write_json, to_json


def register(app: typer.Typer) -> None:
    @app.command("run")
    def run_cmd(
        planner: Annotated[str, typer.Option("--planner", help="gmm or default")] = "gmm",
        seed: Annotated[int, typer.Option("--seed")] = 0,
        out: Annotated[Path | None, typer.Option("--out", help="folder for results.json")] = None,
        config: Annotated[Path | None, typer.Option("--config", help="cell YAML")] = None,
        reproducible: Annotated[
            bool,
            typer.Option(
                "--reproducible",
                help="do not charge planning wall time to the simulated clock (runs repeat "
                "exactly from --seed; times then exclude planning)",
            ),
        ] = False,
        json_out: Annotated[bool, typer.Option("--json")] = False,
    ) -> None:
        """Closed-loop disassembly of the pack: perception, tasks, planning, reactive execution."""
        if planner not in ("gmm", "default"):
            raise UserError(f"--planner: expected 'gmm' or 'default', got '{planner}'")
        from takeapart.loop import DisassemblyLoop
        from takeapart.world.cell import Cell

        cell = Cell.load(config)

        def progress(msg: str) -> None:
            print(f"takeapart run: {msg}", file=sys.stderr, flush=True)

        loop = DisassemblyLoop(
            cell, planner, seed, count_planning_time=not reproducible, progress=progress
        )
        try:
            res = loop.run()
        finally:
            loop.close()
        res["count_planning_time"] = not reproducible
        if out is not None:
            atomic_write_json(out / "results.json", res)
        if json_out:
            sys.stdout.write(to_json(res) + "\n")
            return
        from rich.console import Console
        from rich.table import Table

        t = Table("robot", "object", "time (s)", "path length (m)", "replans", "near", "status")
        for o in res["objects"]:
            t.add_row(
                o["robot"],
                o["id"],
                "-" if o["time_s"] is None else f"{o['time_s']:.1f}",
                f"{o['path_length_m']:.2f}",
                str(o["replans"]),
                str(o["near_collisions"]),
                o["status"] if not o["reason"] else f"{o['status']}: {o['reason'][:60]}",
            )
        con = Console()
        con.print(t)
        con.print(
            f"makespan {res['makespan_s']:.1f} s (simulated), path length "
            f"{res['path_length_m']:.2f} m, collisions {res['collisions']}, "
            f"completed {len(res['completed'])}, failed {len(res['failed'])}, "
            f"wall {res['wall_s']:.1f} s"
        )
        if out is not None:
            con.print(f"results in {out / 'results.json'}")
        if res["failed"]:
            raise typer.Exit(1)
