"""Sweep figures: trials per minute through the local backend and through Ray, the same
trials in the same run (`takeapart bench --only sweep`).

A probe trial is what every real trial starts with, and a little work: a fresh process
imports takeapart, loads the built-in cell and solves IK for its components' pre-grasps
(about 1-2 s of start-up on these machines). A real case-study trial adds tens of seconds of
simulation to that; what the figure measures is what the sweep machinery itself costs and
gains (process start, scheduling, records back). Ray's runtime is started before the clock
runs and stopped after: its start-up (several seconds) is paid once per sweep, not per trial.
"""

from __future__ import annotations

import sys
import time

from takeapart.bench import Figure


def probe_trial(seed: int) -> dict:
    """A small real trial: the built-in cell, IK for every component's pre-grasp."""
    import numpy as np

    from takeapart.planning.queries import pick_goal
    from takeapart.world.cell import Cell

    cell = Cell.load()
    rng = np.random.default_rng(seed)
    solved = 0
    for comp in cell.components:
        for r in cell.robots:
            q0 = r.observation + rng.normal(0.0, 0.01, 6)
            solved += r.ik.solve_nearest(pick_goal(comp), q0) is not None
    return {"seed": seed, "solved": solved}


def _specs(n: int) -> list:
    from takeapart.experiments.sweep import TrialSpec

    return [
        TrialSpec(f"probe_{i}", "takeapart.bench.sweep:probe_trial", {"seed": i}, {"trial": i})
        for i in range(n)
    ]


def _rate(backend: str, n: int, jobs: int, address: str | None = None) -> tuple[float, list]:
    from takeapart.experiments.sweep import run_sweep

    t0 = time.perf_counter()
    recs = run_sweep(_specs(n), backend=backend, jobs=jobs, address=address)
    wall = time.perf_counter() - t0
    bad = [r for r in recs if "error" in r]
    if bad:
        raise RuntimeError(f"bench sweep: {len(bad)} probe trials failed: {bad[0]['error']}")
    return 60.0 * n / wall, [r["solved"] for r in recs]


def figures(quick: bool) -> list[Figure]:
    n, jobs = (4, 2) if quick else (8, 2)
    local, solved_local = _rate("local", n, jobs)
    out = [
        Figure(
            "sweep_trials_per_min_local", local, "trials/min", None, None,
            f"{n} probe trials, {jobs} at a time, each in its own process",
        )
    ]  # fmt: skip
    try:
        import ray
    except ImportError:  # no figure rather than a made-up one
        print("bench sweep: ray not installed (pip install -e '.[cluster]'): no ray figure",
              file=sys.stderr)  # fmt: skip
        return out
    from takeapart.experiments.sweep_ray import start_ray

    _, started = start_ray(None, jobs)
    try:
        rate, solved_ray = _rate("ray", n, jobs)
    finally:
        if started:
            ray.shutdown()
    if solved_ray != solved_local:
        raise RuntimeError("bench sweep: the ray backend's records differ from the local ones")
    out.append(
        Figure(
            "sweep_trials_per_min_ray", rate, "trials/min",
            "local backend, the same trials, in this run", local,
            f"{n} probe trials as Ray tasks on a local runtime with {jobs} CPUs",
        )  # fmt: skip
    )
    return out
