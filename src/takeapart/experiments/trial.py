"""One trial of a case study, in a process of its own:

    python -m takeapart.experiments.trial --case 3 --planner gmm --seed 7 --index 2 --out F

writes the trial's metrics as JSON to F (atomically) and leaves with `os._exit`: OMPL 1.7.0's
Python bindings crash at interpreter exit, and a process per trial also keeps the trials
independent (no state carried over) and lets `compare --jobs J` run them in parallel.
"""

from __future__ import annotations

import argparse
import os
import sys
import traceback
from pathlib import Path

N_EXPERIMENTS = 5  # case study II: five experiments, the trials cycle through them


def run_trial(
    case: int, planner: str, seed: int, index: int, config: str | None = None,
    count_planning_time: bool = True,
    goal_ik: str = "auto",
) -> dict:
    from takeapart.world.cell import Cell

    cell = Cell.load(config)
    if case == 1:
        from takeapart.experiments.case1 import run_trial as case1

        out = case1(cell, planner, seed, count_planning_time)
    elif case == 2:
        from takeapart.experiments.case2 import run_trial as case2

        out = case2(
            cell, planner, index % N_EXPERIMENTS, index // N_EXPERIMENTS, seed,
            count_planning_time,
        )
    elif case == 3:
        from takeapart.experiments.case3 import run_case3, trial_metrics

        res, _, _ = run_case3(cell, planner, seed, count_planning_time, goal_ik=goal_ik)
        out = trial_metrics(res)
    else:
        raise ValueError(f"case must be 1, 2 or 3, got {case}")
    out.update({"case": case, "planner": planner, "seed": seed, "trial": index})
    return out


def main(argv: list[str] | None = None) -> int:
    from takeapart.loop import GOAL_IK

    p = argparse.ArgumentParser(prog="takeapart.experiments.trial")
    p.add_argument("--case", type=int, required=True)
    p.add_argument("--planner", required=True, choices=["gmm", "default"])
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--index", type=int, required=True)
    p.add_argument("--config", default=None)
    p.add_argument("--reproducible", action="store_true")
    p.add_argument("--goal-ik", default="auto", choices=GOAL_IK)
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    from takeapart.fileio import atomic_write_json

    try:
        res = run_trial(
            a.case, a.planner, a.seed, a.index, a.config,
            count_planning_time=not a.reproducible, goal_ik=a.goal_ik,
        )
    except Exception as exc:  # reported to the parent as the trial's failure
        res = {
            "case": a.case, "planner": a.planner, "seed": a.seed, "trial": a.index,
            "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(),
        }
    atomic_write_json(Path(a.out), res)
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
