"""`takeapart cell`: load and check a cell, render every camera to PNG."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from takeapart.fileio import atomic_write_json, atomic_write_text, to_json


def cell_report(config: Path | None, out: Path | None) -> dict:
    """Build the cell, put each robot at its observation pose, render, check; write files."""
    from takeapart.world.cell import Cell

    return report_of(Cell.load(config), out)


def report_of(cell, out: Path | None, checked: tuple | None = None) -> dict:
    """The summary of a built cell with its checks (run here unless `checked` gives the
    checks and frames already), files written under `out`."""
    from takeapart.cell_checks import check_cell
    from takeapart.robots.urdf import write_srdf, write_urdf
    from takeapart.world.images import contact_sheet, write_frame_pngs

    checks, frames = checked if checked is not None else check_cell(cell)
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


def _check_random_args(config: Path | None, seed: int | None, write: Path | None) -> None:
    """Bad --random / --write input stops before anything is drawn or written."""
    from takeapart.errors import UserError

    if seed is None:
        if write is not None:
            raise UserError("--write FILE needs --random SEED (it writes the random cell)")
        return
    if config is not None:
        raise UserError("--random and --config: give one (a random cell or a cell file)")
    if seed < 0:
        raise UserError(f"--random: expected a seed >= 0, got {seed}")
    if write is not None:
        if write.is_dir():
            raise UserError(f"--write {write}: is a folder, expected a file name")
        parent = write.parent if str(write.parent) else Path(".")
        if not parent.is_dir():
            raise UserError(f"--write {write}: no folder '{parent}' to write in")


def random_report(seed: int, write: Path | None, out: Path | None) -> dict:
    """Draw the random cell, write its YAML (atomically) and report it like a loaded one."""
    from takeapart.random_cell import generate, to_yaml

    rc = generate(seed)
    if write is not None:
        atomic_write_text(write, to_yaml(rc.data, seed))
        rc.cell.source = str(write)
    summary = report_of(rc.cell, out, checked=(rc.checks, rc.frames))
    summary["random"] = {
        "seed": seed,
        "draws": rc.tries,
        "file": None if write is None else str(write),
    }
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
        random_seed: Annotated[
            int | None,
            typer.Option(
                "--random",
                metavar="SEED",
                help="draw a random cell from SEED that passes every self-check "
                "(takeapart.random_cell)",
            ),
        ] = None,
        write: Annotated[
            Path | None,
            typer.Option("--write", metavar="FILE", help="write the --random cell's YAML here"),
        ] = None,
    ) -> None:
        """Load and check a cell; render every camera (RGB, depth, segmentation) to PNG."""
        _check_random_args(config, random_seed, write)
        if out is not None:  # a file, or a folder nothing can be written in, stops here
            from takeapart.experiments.tables import check_out_dir

            check_out_dir(out, create=False)
        if random_seed is not None:
            summary = random_report(random_seed, write, out)
        else:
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
        if "random" in summary and summary["random"]["file"]:
            con.print(f"cell file written to {summary['random']['file']}")
        if not all(summary["checks"].values()):
            raise typer.Exit(1)
