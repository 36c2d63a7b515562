"""A cheap stand-in trial for the sweep's interrupt and resume tests in the default run
(`compare --trial-function fake_trial:trial`): deterministic from its seed, slow enough to be
interrupted (FAKE_TRIAL_S seconds, default 1), with case study I's metric names. The real
trial runs through the same sweep in the slow tests."""

from __future__ import annotations

import os
import time

import numpy as np


def trial(
    case: int, planner: str, seed: int, index: int, config: str | None = None,
    count_planning_time: bool = True, goal_ik: str = "auto",
) -> dict:
    rng = np.random.default_rng([seed, 1 if planner == "gmm" else 0])
    t_end = time.monotonic() + float(os.environ.get("FAKE_TRIAL_S", "1.0"))
    x = rng.normal(size=64)
    while time.monotonic() < t_end:  # busy, as a real trial is
        x = np.tanh(x + 0.001)
    v = rng.uniform(0.1, 1.0, 10)
    return {
        "failed": [], "time_s": 10 * v[0], "r1_path_length_m": v[1], "r2_path_length_m": v[2],
        "r1_peak_deviation_m": v[3], "r2_peak_deviation_m": v[4], "replans": int(10 * v[5]),
        "near_collisions": int(10 * v[6]), "collisions": 0, "min_separation_m": v[7],
        "planning_wall_s": time.perf_counter() % 1.0,
        "case": case, "planner": planner, "seed": seed, "trial": index,
    }


def failing_trial(case: int, planner: str, seed: int, index: int, **kw) -> dict:
    """As `trial`, but gmm's trial 1 raises (a trial that failed)."""
    if planner == "gmm" and index == 1:
        raise RuntimeError("this trial fails")
    return trial(case, planner, seed, index, **kw)


def stress_trial(
    cells: str, seed: int, index: int, workdir: str, planner: str = "gmm",
    goal_ik: str = "auto", count_planning_time: bool = True, schedule: str = "paper",
    depth_noise: str = "off",
) -> dict:
    """`stress --trial-function fake_trial:stress_trial`: the real trial's cell and report
    line (`experiments.stress`), with the run replaced by figures from the seed. Every third
    trial (by index) fails one object, and trial 4 touches something. The line says which
    schedule and which depth noise the trial was given."""
    from pathlib import Path

    from takeapart.experiments import stress
    from takeapart.fileio import atomic_write_json

    path = stress.prepare_cell(cells, seed, Path(workdir))
    rng = np.random.default_rng(seed)
    time.sleep(float(os.environ.get("FAKE_TRIAL_S", "0.2")))
    failed = []
    if index % 3 == 2:
        why = f"pre-grasp out of reach ({rng.uniform():.3f} m)"
        failed = [{"id": f"part_{index}", "reason": why}]
    res = {"completed": ["a_1", "b_1"], "failed": failed, "collisions": int(index == 4),
           "makespan_s": float(rng.uniform(100, 200))}
    atomic_write_json(Path(workdir) / stress.RESULTS_FILE, res)
    return {**stress.cell_record(res, seed, path), "index": index, "schedule": schedule,
            "depth_noise": depth_noise}


def dispatch_trial(case: int, planner: str, seed: int, index: int, **kw) -> dict:
    """`compare --trial-function fake_trial:dispatch_trial`: the real trial function
    (`experiments.trial.run_trial`) with each case's own trial replaced by a stand-in that
    reports the goal policy and sampler it was called with (what the command handed down)."""
    from takeapart.experiments import case1, case2, case3, trial

    seen: dict = {}

    def case12(*args, goal_ik: str = "auto", sampler: str = "efficient", **_kw) -> dict:
        seen.update(goal_ik=goal_ik, sampler=sampler)
        return fake(case, planner, seed, index)

    def run3(*args, goal_ik: str = "auto", sampler: str = "efficient", vary_parts=None,
             depth_noise=None, **_kw):  # fmt: skip
        seen.update(goal_ik=goal_ik, sampler=sampler, vary_parts=None if vary_parts is None
                    else vary_parts.to_dict())  # fmt: skip
        if depth_noise is not None:
            seen["depth_noise_rms"] = depth_noise.subpixel_rms
        return {}, None, {}

    def metrics3(res: dict) -> dict:
        return fake(case, planner, seed, index)

    case1.run_trial, case2.run_trial = case12, case12
    case3.run_case3, case3.trial_metrics = run3, metrics3
    out = trial.run_trial(case, planner, seed, index, **kw)
    return {**out, **{f"seen_{k}": str(v) for k, v in seen.items()}}


def fake(case: int, planner: str, seed: int, index: int) -> dict:
    os.environ.setdefault("FAKE_TRIAL_S", "0.05")
    return trial(case, planner, seed, index)
