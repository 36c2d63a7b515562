"""The closed loop's speed: the default job (`takeapart run --reproducible`: case study III,
GMM-informed planner, seed 0) with every fast path on, against the same job with every fast
path off (full renders, every frame integrated, every voxel against every self-filter body,
every pair judged every cycle), run alternately in the same bench run.

`loop_speedup` is simulated makespan / wall time of the loop (first scan to last
confirmation), the median over the repeats; `loop_part_<part>_s` the wall time of each part
of the loop (camera, map, judge, monitor, scans, planning, recording), so the next profile
needs no profiler. Planning wall time is kept off the simulated clock so that both runs do
the same simulated work; the figure's note says whether their results agreed.
"""

from __future__ import annotations

import time

import numpy as np

from takeapart.bench import Figure

PARTS = ("camera", "map", "judge", "monitor", "scans", "planning", "recording")
WALL_KEYS = {"wall_s", "loop_wall_s", "wall_parts_s", "speedup", "planning_wall_s"}


def differences(a, b, path: str = "") -> list[str]:
    """Where two results differ, wall-time keys left out (paths into the JSON)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            if k in WALL_KEYS:
                continue
            if k not in a or k not in b:
                out.append(f"{path}/{k}: only in {'the second' if k in b else 'the first'}")
                continue
            out += differences(a[k], b[k], f"{path}/{k}")
        return out
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            return [f"{path}: {len(a)} items against {len(b)}"]
        out = []
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            out += differences(x, y, f"{path}[{i}]")
        return out
    return [] if a == b else [f"{path}: {a!r} against {b!r}"]


def _job(fast):
    import json

    from takeapart.experiments.case3 import run_case3
    from takeapart.fileio import to_json
    from takeapart.world.cell import Cell

    t0 = time.perf_counter()
    res, _, _ = run_case3(Cell.load(), "gmm", 0, count_planning_time=False, record=True, fast=fast)
    res = json.loads(to_json(res))  # as results.json holds it
    res["_total_s"] = time.perf_counter() - t0
    return res


def figures(quick: bool) -> list[Figure]:
    from takeapart.runtime.fast import FastPaths

    repeats = 1 if quick else 3
    fast_runs, base_runs = [], []
    for _ in range(repeats):  # alternately, so that the machine's drift hits both alike
        fast_runs.append(_job(FastPaths()))
        base_runs.append(_job(FastPaths.off()))
    diff = differences(
        {k: v for k, v in fast_runs[0].items() if k != "_total_s"},
        {k: v for k, v in base_runs[0].items() if k != "_total_s"},
    )
    same = "results identical to the baseline's" if not diff else f"results DIFFER: {diff[:3]}"

    def med(runs, f) -> float:
        return float(np.median([f(r) for r in runs]))

    makespan = fast_runs[0]["makespan_s"]
    out = [
        Figure(
            "loop_speedup",
            med(fast_runs, lambda r: r["makespan_s"] / r["loop_wall_s"]),
            "x",
            "the same job with every fast path off",
            med(base_runs, lambda r: r["makespan_s"] / r["loop_wall_s"]),
            note=f"simulated s / loop wall s, {makespan:.1f} s simulated, median of "
            f"{repeats}; {same}",
        ),
        Figure(
            "loop_wall_s",
            med(fast_runs, lambda r: r["loop_wall_s"]),
            "s",
            "every fast path off",
            med(base_runs, lambda r: r["loop_wall_s"]),
            note="first scan to last confirmation",
        ),
        Figure(
            "run_total_s",
            med(fast_runs, lambda r: r["_total_s"]),
            "s",
            "every fast path off",
            med(base_runs, lambda r: r["_total_s"]),
            note="the job with its swept volumes and recording (no files written), in-process",
        ),
    ]
    for part in PARTS:
        out.append(
            Figure(
                f"loop_part_{part}_s",
                med(fast_runs, lambda r, p=part: r["wall_parts_s"][p]),
                "s",
                "every fast path off",
                med(base_runs, lambda r, p=part: r["wall_parts_s"][p]),
            )
        )
    fr = fast_runs[0]["wall_parts_s"]
    out.append(
        Figure(
            "loop_frames_integrated",
            float(fr["integrated"]),
            "frames",
            "frames due (10 Hz)",
            float(fr["frames"]),
            note="fixed-camera frames that changed the map's inputs",
        )
    )
    return out
