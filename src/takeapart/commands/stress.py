"""`takeapart stress --cells default|random --trials N [--faults LIST] [--seed S] [--jobs J]
[--schedule paper|concurrent|table] [--depth-noise off|d435] [--backend local|ray] [--resume]
[--out DIR] [--json]`:
N whole jobs (N per fault with --faults: `takeapart.experiments.faults`; the report then has
a `faults` block), each a `takeapart run` in a process of its own
(`takeapart.experiments.stress`), on the built-in cell with trial seeds derived from --seed,
or on N random cells (trial i's cell from its seed), under the paper's schedule unless
--schedule says otherwise, with exact depth unless --depth-noise names a sensor model (each
trial's cameras then draw their noise from its seed; stress.json says which, `depth_noise`).

Per cell it reports what was done, what failed and why, contacts and makespan; the totals are
`trials`, `seed`, `ok_rate`, `contacts` and `reasons` (keys in DESIGN.md). Every cell that
is not ok is kept with its results under `DIR/failing/<key>/` (without --out, DIR is a fresh
folder in the temporary directory, named in the report). Exit status 0 when every cell is ok
(every object done, no contact), 1 when one is not, 2 for a user mistake, 130 / 143 when
stopped by SIGINT / SIGTERM (finished trials kept, continue with --resume).
"""

from __future__ import annotations

import sys
import tempfile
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
    Schedule,
    allow_fallback,
    check_depth_noise,
    check_goal_ik,
    check_number,
    check_schedule,
    check_sweep_options,
    seed_option,
)
from takeapart.commands.run import ModelsDir, use_models
from takeapart.errors import UserError
from takeapart.fileio import atomic_write_json, to_json


def register(app: typer.Typer) -> None:
    @app.command("stress")
    def stress_cmd(
        cells: Annotated[
            str, typer.Option("--cells", help="default (the built-in cell) or random")
        ] = "default",
        trials: Annotated[int, typer.Option("--trials", help="number of whole jobs")] = 10,
        seed: Annotated[int, seed_option()] = 0,
        jobs: Annotated[
            int, typer.Option("--jobs", help="trials in parallel processes (0: one per core)")
        ] = 1,
        planner: Annotated[str, typer.Option("--planner", help="gmm or default")] = "gmm",
        out: Annotated[
            Path | None, typer.Option("--out", help="folder for trials and failing cells")
        ] = None,
        reproducible: Reproducible = False,
        goal_ik: GoalIk = "auto",
        backend: Backend = "local",
        address: Address = None,
        resume: Resume = False,
        fallback_model: AllowFallbackModel = False,
        models: ModelsDir = None,
        trial_function: Annotated[
            str | None, typer.Option("--trial-function", hidden=True)
        ] = None,  # tests only: another trial function ("module:name") through the same sweep
        faults: Annotated[
            str | None,
            typer.Option("--faults", help="faults (--trials each): none, drop, slip, outage, "
                         "blocker, occlusion, singular-start, deadlock"),
        ] = None,
        max_condition: Annotated[
            float,
            typer.Option("--max-condition", help="condition-number limit (of J J^T) every "
                         "planned state keeps"),
        ] = 1e4,
        schedule: Schedule = "paper",
        depth_noise: DepthNoiseOption = "off",
        json_out: Annotated[bool, typer.Option("--json")] = False,
    ) -> None:
        """Many whole jobs on the built-in cell or on random cells: done, failed, contacts.
        Under the paper's schedule unless --schedule says otherwise: the faults' moments (a
        random moment of a random task) and the figures recorded so far are the paper's."""
        from takeapart.experiments import stress as st

        check_goal_ik(goal_ik)
        check_schedule(schedule)
        check_depth_noise(depth_noise)
        if cells not in st.CELLS:
            raise UserError(f"--cells: expected {' or '.join(st.CELLS)}, got '{cells}'")
        if planner not in ("gmm", "default"):
            raise UserError(f"--planner: expected 'gmm' or 'default', got '{planner}'")
        if trials < 1:
            raise UserError(f"--trials: expected a positive number, got {trials}")
        jobs = check_sweep_options(backend, address, jobs)
        check_number("--max-condition", max_condition, positive=True)
        fault_names = None
        if faults is not None:
            from takeapart.experiments.faults import parse_faults

            try:
                fault_names = parse_faults(faults)
            except ValueError as exc:
                raise UserError(f"--faults: {exc}") from None
        if resume and out is None:
            raise UserError("--resume: give the folder of the sweep to continue with --out DIR")
        if out is not None:
            from takeapart.experiments.tables import check_out_dir

            check_out_dir(out, create=False)
        env = use_models(models)
        allow_fallback(fallback_model)
        if fallback_model:
            from takeapart.planning.guidance import FALLBACK_ENV

            env[FALLBACK_ENV] = "1"
        if cells == "default" and planner == "gmm":  # a missing model stops here, not N times
            from takeapart.planning.guidance import check_models
            from takeapart.world.cell import Cell

            check_models(Cell.load(), allow_fallback=fallback_model)
        from takeapart.cli import Terminated
        from takeapart.experiments.sweep import prepare_sweep

        folder = out if out is not None else Path(tempfile.mkdtemp(prefix="takeapart-stress-"))
        folder = folder.resolve()
        function = trial_function or st.TRIAL_FUNCTION
        specs = st.trial_specs(
            cells, trials, seed, folder, planner, goal_ik, not reproducible, env, function,
            faults=fault_names, max_condition=max_condition, schedule=schedule,
            depth_noise=depth_noise,
        )
        manifest = {
            "sweep": "stress", "cells": cells, "trials": trials, "seed": seed,
            "planner": planner, "reproducible": reproducible, "goal_ik": goal_ik,
            "allow_fallback_model": fallback_model, "models": env.get("TAKEAPART_MODELS"),
            "trial_function": function, "faults": fault_names, "max_condition": max_condition,
            "schedule": schedule,
            # only when on: a sweep begun before the option resumes with the manifest it wrote
            **({"depth_noise": depth_noise} if depth_noise != "off" else {}),
        }  # fmt: skip
        finished = prepare_sweep(out, manifest, [s.key for s in specs], resume)
        from rich.console import Console

        err = Console(file=sys.stderr)
        count = {"done": 0}

        def done(line: dict) -> None:
            count["done"] += 1
            what = "kept" if line.get("resumed") else ("ok" if line["ok"] else "NOT ok")
            why = "; ".join(f"{f['id']}: {f['reason']}" for f in line["failed"][:3])
            err.print(
                f"{count['done']}/{len(specs)}: {line.get('key')} seed {line['seed']} {what}"
                + (f" ({why})" if why and not line["ok"] else "")
                + (f", {line['contacts']} contacts" if line["contacts"] else ""),
                soft_wrap=True, highlight=False,
            )

        try:
            res = st.stress(
                specs, trials, seed, cells, folder, manifest=manifest, finished=finished,
                backend=backend, jobs=jobs, address=address, on_done=done,
            )  # fmt: skip
        except (KeyboardInterrupt, Terminated):
            kept = f"; they are in {folder / 'trials'}, continue with --resume" if out else ""
            err.print(f"stress: stopped after {count['done']} of {len(specs)} trials{kept}",
                      soft_wrap=True)  # fmt: skip
            raise
        res.update({"planner": planner, "jobs": jobs, "backend": backend, "schedule": schedule,
                    "depth_noise": depth_noise})  # fmt: skip
        atomic_write_json(folder / "stress.json", res)
        if json_out:
            sys.stdout.write(to_json(res) + "\n")
        else:
            _print(res)
        if res["ok"] < len(res["cells"]):
            raise typer.Exit(1)


def _print(res: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    con = Console()
    t = Table("cell", "seed", "ok", "done", "failed", "contacts", "makespan_s",
              title=f"takeapart stress: {res['trials']} {res['cells_kind']} cells")  # fmt: skip
    for i, c in enumerate(res["cells"]):
        ms = "-" if c["makespan_s"] is None else f"{c['makespan_s']:.1f}"
        t.add_row(str(i), str(c["seed"]), "yes" if c["ok"] else "NO", str(len(c["completed"])),
                  str(len(c["failed"])), str(c["contacts"]), ms)  # fmt: skip
    con.print(t)
    con.print(
        f"ok {res['ok']}/{len(res['cells'])} (ok_rate {res['ok_rate']:.3f}), contacts "
        f"{res['contacts']}, wall {res['wall_s']:.0f} s", highlight=False,
    )  # fmt: skip
    for reason, n in res["reasons"].items():
        con.print(f"  {n} x {reason}", soft_wrap=True, highlight=False)
    for name, f in res.get("faults", {}).items():
        extra = "-" if f["extra_time_s"] is None else f"{f['extra_time_s']:+.1f} s"
        con.print(
            f"fault {name}: recovered {f['recovered']}/{f['trials']}, contacts {f['contacts']}, "
            f"not injected {f['not_injected']}, extra time {extra}", highlight=False,
        )  # fmt: skip
    if res["ok"] < len(res["cells"]):
        con.print(f"failing cells kept in {res['failing']}", soft_wrap=True)
