"""`takeapart demos`: generate checked expert demonstrations in the simulated cell.

    takeapart demos --robot R --stage pick|place --count N [--seed N] --out FILE [--json]

Robot R is the expert (it goes from a start to a pick or place goal) while the other robot of
the cell moves at random through the shared workspace; every demonstration is checked
collision-free (exact planning scene with the other robot's replica at its state at each time,
motion bound between samples, the simulator) and within the joint limits
(`takeapart.demos`). The file is written atomically, as NPZ or CSV by the suffix of
FILE (`takeapart.learning.demos`, docs/demonstrations.md). Without --json a short summary is
printed; with --json stdout holds one JSON object: `count`, `robot`, `stage`, `seed`,
`rejected` (rejected attempts), `rejected_by_reason`, `attempts`, `mean_duration_s`,
`mean_path_length_m`, `samples`, `min_clearance_m` (the smallest exact d_total over all
samples, the few mm allowed at a grasp included), `wall_s`, `wall_s_per_demo` and `path`.
Progress goes to stderr.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console

from takeapart.demos import GeneratedDemo, generate_demonstrations
from takeapart.errors import UserError
from takeapart.fileio import to_json
from takeapart.learning.demos import STAGES, save_demonstrations
from takeapart.world.cell import Cell

SUFFIXES = (".npz", ".csv")


def demos(
    robot: Annotated[
        str | None, typer.Option("--robot", help="The demonstrating robot (e.g. r1).")
    ] = None,
    stage: Annotated[str | None, typer.Option("--stage", help="pick or place.")] = None,
    count: Annotated[int, typer.Option("--count", help="Number of demonstrations.")] = 10,
    seed: Annotated[int, typer.Option("--seed", min=0, help="Random seed.")] = 0,
    out: Annotated[
        Path | None, typer.Option("--out", help="Output file (.npz or .csv).")
    ] = None,
    config: Annotated[
        Path | None, typer.Option("--config", help="Cell file (default: the built-in cell).")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Generate checked expert demonstrations (the other robot moving at random)."""
    if stage is None or stage not in STAGES:
        raise UserError(f"demos: --stage {stage!r}: expected one of {'|'.join(STAGES)}")
    if count < 1:
        raise UserError(f"demos: --count {count}: expected at least 1")
    if out is None:
        raise UserError("demos: give the output file with --out FILE (.npz or .csv)")
    if out.suffix.lower() not in SUFFIXES:
        raise UserError(
            f"demos: --out {out}: unknown suffix {out.suffix!r}; expected .npz or .csv"
        )
    if out.exists() and out.is_dir():
        raise UserError(f"demos: --out {out}: is a folder, expected a file")
    cell = Cell.load(config)
    names = [r.name for r in cell.robots]
    if robot is None or robot not in names:
        raise UserError(f"demos: --robot {robot!r}: expected one of {', '.join(names)}")
    err = Console(stderr=True)

    def progress(i: int, rec: GeneratedDemo) -> None:
        err.print(
            f"{robot}/{stage} {i + 1}/{count}: {rec.part_label}, {rec.demo.duration_s:.2f} s, "
            f"{rec.demo.n_samples} samples, {rec.attempts} attempt(s)"
        )

    result = generate_demonstrations(
        robot, stage, count, np.random.default_rng(seed), cell=cell, progress=progress
    )
    path = save_demonstrations(out, result.demos)
    summary = {**result.summary(), "seed": seed, "path": str(path)}
    if as_json:
        typer.echo(to_json(summary))
        return
    console = Console()
    console.print(
        f"{summary['count']} {stage} demonstrations of {robot} -> {path}\n"
        f"  rejected attempts: {summary['rejected']} {summary['rejected_by_reason']}\n"
        f"  mean duration {summary['mean_duration_s']:.2f} s, mean path length "
        f"{summary['mean_path_length_m']:.3f} m, {summary['samples']} samples, "
        f"min clearance {summary['min_clearance_m']:.3f} m, "
        f"{summary['wall_s_per_demo']:.2f} s per demonstration",
        soft_wrap=True,
    )


def register(app: typer.Typer) -> None:
    """Add `demos` to the `takeapart` command."""
    app.command("demos")(demos)
