"""`takeapart compare --case 1|2|3 --trials N`: both planners side by side, the paper's
tables with mean ± std and Welch's t-test, a progress bar on stderr, and with `--out DIR`
`compare.json`, `trials.csv`, `summary.csv` and `report.html` with its figures."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Annotated

import typer

from takeapart.commands.options import GoalIk, Reproducible, check_goal_ik
from takeapart.errors import UserError
from takeapart.fileio import atomic_write_json, to_json


def register(app: typer.Typer) -> None:
    @app.command("compare")
    def compare_cmd(
        case: Annotated[int, typer.Option("--case", help="case study: 1, 2 or 3")] = 3,
        trials: Annotated[int, typer.Option("--trials", help="trials per planner")] = 5,
        seed: Annotated[int, typer.Option("--seed")] = 0,
        jobs: Annotated[
            int, typer.Option("--jobs", help="trials in parallel processes (0: one per core)")
        ] = 1,
        out: Annotated[Path | None, typer.Option("--out", help="folder for the results")] = None,
        config: Annotated[Path | None, typer.Option("--config", help="cell YAML")] = None,
        reproducible: Reproducible = False,
        goal_ik: GoalIk = "auto",
        json_out: Annotated[bool, typer.Option("--json")] = False,
    ) -> None:
        """Default against GMM-informed RRTConnect over N trials of a case study."""
        check_goal_ik(goal_ik)
        if case not in (1, 2, 3):
            raise UserError(f"--case: expected 1, 2 or 3, got {case}")
        if trials < 1:
            raise UserError(f"--trials: expected a positive number, got {trials}")
        if jobs < 0:
            raise UserError(f"--jobs: expected 0 (one per core) or more, got {jobs}")
        jobs = jobs or (os.cpu_count() or 1)
        if out is not None:
            from takeapart.experiments.tables import check_out_dir

            check_out_dir(out)
        if config is not None:
            from takeapart.world.cell import Cell

            Cell.load(config)  # a bad cell file stops here, not in every trial
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

        from takeapart.experiments.compare import compare

        err = Console(file=sys.stderr)
        with Progress(
            "[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
            TimeElapsedColumn(), console=err, transient=False,
        ) as bar:
            task = bar.add_task(f"case {case}: {trials} trials x 2 planners", total=2 * trials)

            def done(r: dict) -> None:
                bar.advance(task)
                if "error" in r:
                    err.print(f"trial {r['planner']} {r['trial']}: {r['error']}")
                elif not err.is_terminal:  # a log file gets one line per trial instead
                    n = int(bar.tasks[0].completed)
                    err.print(f"{n}/{2 * trials}: {r['planner']} trial {r['trial']} done")

            res = compare(
                case, trials, seed, jobs, None if config is None else str(config),
                reproducible, on_done=done, goal_ik=goal_ik,
            )
        if out is not None:
            from takeapart.experiments.report import write_compare_report
            from takeapart.experiments.tables import write_compare_csv

            write_compare_csv(out, res)
            write_compare_report(out, res)
            atomic_write_json(out / "compare.json", res)
        if json_out:
            sys.stdout.write(to_json(res) + "\n")
            return
        from takeapart.experiments.tables import compare_table

        con = Console()
        con.print(compare_table(res))
        n_failed = {p: len(v) for p, v in res["failed"].items()}
        con.print(
            f"case {case}: {trials} trials per planner, {jobs} jobs, wall {res['wall_s']:.0f} s;"
            f" failures: {n_failed}"
        )
        if out is not None:
            con.print(f"results in {out / 'compare.json'}, report in {out / 'report.html'}")
