"""`takeapart cell`: load and check a cell, render every camera to PNG."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from takeapart.fileio import atomic_write_json, atomic_write_text, to_json


def cell_report(config: Path | None, out: Path | None) -> dict:
    """Build the cell, put each robot at its observation pose, render, check; write files."""
    from takeapart.cell_checks import run_checks
    from takeapart.robots.urdf import write_srdf, write_urdf
    from takeapart.world.cell import Cell
    from takeapart.world.images import contact_sheet, write_frame_pngs
    from takeapart.world.sim import SimulatedCell

    cell = Cell.load(config)
    with SimulatedCell(cell) as sim:
        for r in cell.robots:
            sim.set_joint_positions(r.name, r.observation if r.observation is not None else r.home)
        frames = {}
        for r in cell.robots:
            if r.camera is not None:
                frames[r.camera.name] = sim.render_robot_camera(r.name)
        for cam in cell.cameras:
            frames[cam.name] = sim.render_fixed_camera(cam.name)
        checks = run_checks(cell, sim, frames)
    summary = cell.summary()
    summary["checks"] = {c.name: c.passed for c in checks}
    summary["check_details"] = {c.name: c.detail for c in checks}
    summary["images"] = {}
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        for name, f in frames.items():
            summary["images"][name] = write_frame_pngs(f, out)
        summary["images"]["overview"] = contact_sheet(list(frames.values()), out / "cameras.png")
        for r in cell.robots:
            T_fc = r.camera.T_flange_camera if r.camera else None
            atomic_write_text(
                out / f"{r.name}.urdf",
                write_urdf(r.params, r.tool, T_flange_camera=T_fc, name=r.name),
            )
            atomic_write_text(out / f"{r.name}.srdf", write_srdf(r.name))
        atomic_write_json(out / "cell.json", summary)
    return summary


def register(app: typer.Typer) -> None:
    @app.command("cell")
    def cell_cmd(
        config: Annotated[
            Path | None, typer.Option("--config", help="cell YAML file (default: built-in)")
        ] = None,
        out: Annotated[
            Path | None, typer.Option("--out", help="folder for images and cell.json")
        ] = None,
        json_out: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
    ) -> None:
        """Load and check a cell; render every camera (RGB, depth, segmentation) to PNG."""
        if out is not None:  # a file, or a folder nothing can be written in, stops here
            from takeapart.experiments.tables import check_out_dir

            check_out_dir(out, create=False)
        summary = cell_report(config, out)
        if json_out:
            sys.stdout.write(to_json(summary) + "\n")
            return
        from rich.console import Console
        from rich.table import Table

        con = Console()
        con.print(f"[bold]cell[/bold] {summary['name']} ({summary['source']})")
        t = Table("robot", "model", "tool", "base")
        for r in summary["robots"]:
            t.add_row(r["name"], r["model"], r["tool"], str(r["base_xyz"]))
        con.print(t)
        t = Table("component", "label", "enabled", "centre")
        for c in summary["components"]:
            t.add_row(c["id"], c["label"], str(c["enabled"]), str(c["center"]))
        con.print(t)
        t = Table("camera", "kind")
        for c in summary["cameras"]:
            t.add_row(c["name"], c["kind"])
        con.print(t)
        t = Table("check", "result", "detail")
        for name, ok in summary["checks"].items():
            t.add_row(
                name,
                "[green]pass[/green]" if ok else "[red]FAIL[/red]",
                summary["check_details"][name],
            )
        con.print(t)
        if out is not None:
            con.print(f"images and cell.json in {out}")
        if not all(summary["checks"].values()):
            raise typer.Exit(1)
