"""`takeapart compare --case 1|2|3 --trials N`: both planners side by side, the paper's
tables with mean ± std and Welch's t-test, a progress bar on stderr, and with `--out DIR`
`compare.json`, `trials.csv`, `summary.csv` and `report.html` with its figures.

The comparison is a sweep (`takeapart.experiments.sweep`): with `--out DIR` every trial is
written to `DIR/trials/<planner>_<i>.json` as it finishes, and `--resume` continues a stopped
comparison from them. `--backend ray` runs each trial as a Ray task (`--address` joins an
existing cluster). Exit status 0 when every trial ran, 1 when one failed, 130 / 143 when
stopped by SIGINT / SIGTERM (the finished trials are kept, no trial process is left).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from takeapart.commands.options import (
    Address,
    AllowFallbackModel,
    Backend,
    DepthNoiseOption,
    GoalIk,
    Reproducible,
    Resume,
    Sampler,
    Schedule,
    VaryParts,
    allow_fallback,
    check_depth_noise,
    check_goal_ik,
    check_sampler,
    check_schedule,
    check_sweep_options,
    seed_option,
)
from takeapart.errors import UserError
from takeapart.fileio import atomic_write_json, to_json


def register(app: typer.Typer) -> None:
    @app.command("compare")
    def compare_cmd(
        case: Annotated[int, typer.Option("--case", help="case study: 1, 2 or 3")] = 3,
        trials: Annotated[int, typer.Option("--trials", help="trials per planner")] = 5,
        seed: Annotated[int, seed_option()] = 0,
        jobs: Annotated[
            int, typer.Option("--jobs", help="trials in parallel processes (0: one per core)")
        ] = 1,
        out: Annotated[Path | None, typer.Option("--out", help="folder for the results")] = None,
        config: Annotated[Path | None, typer.Option("--config", help="cell YAML")] = None,
        reproducible: Reproducible = False,
        goal_ik: GoalIk = "auto",
        schedule: Schedule = "paper",
        sampler: Sampler = "efficient",
        vary_parts: VaryParts = True,
        depth_noise: DepthNoiseOption = "off",
        backend: Backend = "local",
        address: Address = None,
        resume: Resume = False,
        fallback_model: AllowFallbackModel = False,
        trial_function: Annotated[
            str | None, typer.Option("--trial-function", hidden=True)
        ] = None,  # tests only: another trial function ("module:name") through the same sweep
        json_out: Annotated[bool, typer.Option("--json")] = False,
    ) -> None:
        """Default against GMM-informed RRTConnect over N trials of a case study."""
        check_goal_ik(goal_ik)
        check_sampler(sampler)
        check_schedule(schedule)
        check_depth_noise(depth_noise)
        if depth_noise != "off" and case != 3:
            raise UserError(
                f"--depth-noise: only case 3 puts noise on its cameras, not case {case}"
            )
        if schedule != "paper" and case != 3:
            raise UserError(f"--schedule: case {case} has no schedule (only case 3 has tasks)")
        if case not in (1, 2, 3):
            raise UserError(f"--case: expected 1, 2 or 3, got {case}")
        if trials < 1:
            raise UserError(f"--trials: expected a positive number, got {trials}")
        jobs = check_sweep_options(backend, address, jobs)
        if resume and out is None:
            raise UserError("--resume: give the folder of the sweep to continue with --out DIR")
        if out is not None:
            from takeapart.experiments.tables import check_out_dir

            check_out_dir(out, create=False)
        from takeapart.cli import Terminated
        from takeapart.experiments.compare import TRIAL_FUNCTION, compare, trial_specs
        from takeapart.experiments.sweep import prepare_sweep
        from takeapart.planning.guidance import FALLBACK_ENV, check_models, fallbacks
        from takeapart.world.cell import Cell

        cell = Cell.load(config)  # a bad cell file stops here, not in every trial
        if case == 3:  # and so do relations by id that the trials' schedule cannot release
            from takeapart.loop_schedule import cell_policy
            from takeapart.tasks.lookup import LookupTable

            cell_policy(cell, schedule, LookupTable.default({r.tool.name for r in cell.robots}))
        allow_fallback(fallback_model)
        models = check_models(cell, allow_fallback=fallback_model)  # the gmm planner's
        config_path = None if config is None else str(config.resolve())
        env = {FALLBACK_ENV: "1"} if fallback_model else {}
        function = trial_function or TRIAL_FUNCTION
        from takeapart.world.variation import PartTolerance

        tol = PartTolerance() if vary_parts else None
        specs = trial_specs(case, trials, seed, config_path, reproducible, goal_ik, env, function,
                            schedule=schedule, sampler=sampler, vary_parts=tol,
                            depth_noise=depth_noise)  # fmt: skip
        manifest = {
            "sweep": "compare", "case": case, "trials": trials, "seed": seed,
            "config": config_path, "reproducible": reproducible, "goal_ik": goal_ik,
            "schedule": schedule, "sampler": sampler, "vary_parts": vary_parts,
            "allow_fallback_model": fallback_model, "trial_function": function,
        }  # fmt: skip
        if depth_noise != "off":  # the manifests of earlier sweeps stay as they were (--resume)
            manifest["depth_noise"] = depth_noise
        finished = prepare_sweep(out, manifest, [s.key for s in specs], resume)
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

        err = Console(file=sys.stderr)
        total = len(specs)
        where = f"{backend}" + (f" at {address}" if address else "")
        count = {"done": 0}
        with Progress(
            "[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
            TimeElapsedColumn(), console=err, transient=False,
        ) as bar:
            task = bar.add_task(
                f"case {case}: {trials} trials x 2 planners ({where})", total=total
            )

            def done(r: dict) -> None:
                count["done"] += 1
                bar.advance(task)
                what = "kept" if r.get("resumed") else "done"
                if "error" in r:
                    err.print(f"trial {r['planner']} {r['trial']}: {r['error']}")
                elif not err.is_terminal:  # a log file gets one line per trial instead
                    err.print(f"{count['done']}/{total}: {r['planner']} trial {r['trial']} {what}")

            try:
                res = compare(
                    case, trials, seed, jobs, config_path, reproducible, on_done=done,
                    goal_ik=goal_ik, schedule=schedule, specs=specs, out_dir=out, manifest=manifest,
                    finished=finished, backend=backend, address=address, sampler=sampler,
                    vary_parts=tol, depth_noise=depth_noise,
                )  # fmt: skip
            except (KeyboardInterrupt, Terminated):
                kept = f"; they are in {out / 'trials'}, continue with --resume" if out else ""
                err.print(
                    f"compare: stopped after {count['done']} of {total} trials{kept}",
                    soft_wrap=True,
                )
                raise
        res["models"] = models
        res["fallback_models"] = fallbacks(models)
        n_errors = sum(1 for p in res["planners"].values() for r in p["trials"] if "error" in r)
        if out is not None:
            from takeapart.experiments.report import write_compare_report
            from takeapart.experiments.tables import write_compare_csv

            write_compare_csv(out, res)
            write_compare_report(out, res)
            atomic_write_json(out / "compare.json", res)
        if json_out:
            sys.stdout.write(to_json(res) + "\n")
        else:
            from takeapart.experiments.tables import compare_table

            con = Console()
            con.print(compare_table(res))
            n_failed = {p: len(v) for p, v in res["failed"].items()}
            con.print(
                f"case {case}: {trials} trials per planner, {jobs} jobs ({where}), wall "
                f"{res['wall_s']:.0f} s; failures: {n_failed}"
            )
            if out is not None:
                con.print(f"results in {out / 'compare.json'}, report in {out / 'report.html'}")
        if n_errors:
            err.print(f"compare: {n_errors} of {total} trials failed (see 'failed')")
            raise typer.Exit(1)
