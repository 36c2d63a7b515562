"""What bounds the closed loop's speedup on this machine (issue 13's `loop_speedup` >= 20).

Runs the job of `takeapart bench --only loop` once (case study III's cell, GMM-informed
planner, seed 0, planning time off the simulated clock, every fast path on) with PyBullet's
`getCameraImage` and the detector's `detect` timed call by call, and prints one JSON object:
the simulated makespan, the loop's wall time and its parts, the renders per size (count, total,
median), the detector's passes, and the speedup that the scans' renders alone allow.

Why the scan renders bound it: the eye-in-hand cameras move with the arms, so no pixel of one
scan's image carries over to the next (the fixed camera's changed-pixel paths do not apply);
the detector needs the full 640x480 RGB with the shadows it was trained on; and PyBullet's
TinyRenderer, the only renderer without a GPU, draws on one core. The bound with the renders
spread perfectly over every core is printed beside it (nothing in PyBullet does that).

    .venv/bin/python benchmarks/loop_floor.py > loop_floor.json
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import time
from collections import defaultdict


def main() -> int:
    import pybullet

    from takeapart.bench.loop import _job
    from takeapart.perception.detector import YoloSegDetector
    from takeapart.runtime.fast import FastPaths

    renders: dict[str, list[float]] = defaultdict(list)
    detects: list[float] = []
    render, detect = pybullet.getCameraImage, YoloSegDetector.detect

    def timed_render(width, height, *args, **kw):
        t = time.perf_counter()
        out = render(width, height, *args, **kw)
        renders[f"{width}x{height} shadow={kw.get('shadow', 1)}"].append(time.perf_counter() - t)
        return out

    def timed_detect(self, *args, **kw):
        t = time.perf_counter()
        out = detect(self, *args, **kw)
        detects.append(time.perf_counter() - t)
        return out

    pybullet.getCameraImage = timed_render
    YoloSegDetector.detect = timed_detect
    try:
        res = _job(FastPaths())
    finally:
        pybullet.getCameraImage, YoloSegDetector.detect = render, detect
    makespan, loop_wall = res["makespan_s"], res["loop_wall_s"]
    scan_key = max(renders, key=lambda k: int(k.split("x")[0]))  # the scans' 640x480
    scan_s = sum(renders[scan_key])
    cores = os.cpu_count() or 1
    out = {
        "makespan_s": makespan,
        "loop_wall_s": loop_wall,
        "speedup": makespan / loop_wall,
        "wall_parts_s": res["wall_parts_s"],
        "scans": res["scans"],
        "renders": {
            k: {"count": len(v), "total_s": sum(v), "median_ms": 1e3 * statistics.median(v)}
            for k, v in sorted(renders.items())
        },
        "detector": {
            "passes": len(detects),
            "total_s": sum(detects),
            "median_ms": 1e3 * statistics.median(detects) if detects else None,
        },
        "budget_at_20x_s": makespan / 20.0,
        "scan_renders_s": scan_s,
        "speedup_bound_scan_renders": makespan / scan_s,
        "cores": cores,
        "speedup_bound_scan_renders_all_cores": makespan * cores / scan_s,
        "speedup_bound_scan_renders_and_detector_all_cores": (
            makespan * cores / (scan_s + sum(detects))
        ),
    }
    sys.stdout.write(json.dumps(out, indent=2) + "\n")
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    os._exit(main())  # OMPL's bindings crash at interpreter exit (shared/STACK.md)
