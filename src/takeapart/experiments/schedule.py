"""Who moved when: the run's timeline, each robot's idle time and the time two or more robots
moved at once, from the executed motions (simulated time), keyed by the cell's robot names.

- `timeline`: per robot, its motions in time order (`label`, `stage`, `t_start`, `t_end`,
  `status`);
- `idle_s`: per robot, the makespan less the time its joints moved;
- `concurrent_motion_s`: the length of the time during which at least two robots' joints
  moved.

A robot moves while its joint positions change from one control cycle to the next (a motion
record's `q_path` / `t_path`): the time a motion stands still (planning, waiting for its way
to clear, yielding) is not motion. A record without a path counts from `t_start` to `t_end`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np


def _union(intervals: Iterable[tuple[float, float]]) -> list[tuple[float, float]]:
    out: list[tuple[float, float]] = []
    for a, b in sorted(intervals):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def _length(intervals: Iterable[tuple[float, float]]) -> float:
    return float(sum(b - a for a, b in intervals))


MOVING_RAD = 1e-7  # a joint step larger than this between two cycles is motion


def moving_intervals(m: Any, end: float) -> list[tuple[float, float]]:
    """When the joints of motion record `m` moved (module docstring)."""
    q = getattr(m, "q_path", None)
    t = getattr(m, "t_path", None)
    if q is None or t is None or len(q) < 2 or len(q) != len(t):
        return [(float(m.t_start), float(end))]
    q = np.asarray(q, float)
    t = np.asarray(t, float)
    step = np.max(np.abs(np.diff(q, axis=0)), axis=1) > MOVING_RAD
    return _union((float(t[i]), float(t[i + 1])) for i in np.flatnonzero(step))


def schedule_metrics(records: Sequence[Any], robots: Sequence[str], makespan_s: float) -> dict:
    """`timeline`, `idle_s` and `concurrent_motion_s` of the motions `records` (each with
    `robot`, `label`, `stage`, `t_start`, `t_end`, `status`, and where it has them `q_path`,
    `t_path`); an unfinished motion counts up to the makespan."""
    per: dict[str, list[tuple[float, float]]] = {r: [] for r in robots}
    sched: dict[str, list[dict]] = {r: [] for r in robots}
    for m in sorted(records, key=lambda m: m.t_start):
        end = m.t_end if m.t_end is not None else makespan_s
        if m.robot not in per:
            continue
        per[m.robot] += moving_intervals(m, end)
        sched[m.robot].append({"label": m.label, "stage": m.stage, "t_start": float(m.t_start),
                               "t_end": float(end), "status": m.status})  # fmt: skip
    unions = {r: _union(v) for r, v in per.items()}
    idle = {r: max(0.0, float(makespan_s) - _length(u)) for r, u in unions.items()}
    # sweep over interval ends: time with >= 2 robots moving
    events = sorted([(a, 1) for u in unions.values() for a, _ in u]
                    + [(b, -1) for u in unions.values() for _, b in u])  # fmt: skip
    both, n, t_prev = 0.0, 0, 0.0
    for t, d in events:
        if n >= 2:
            both += t - t_prev
        n += d
        t_prev = t
    return {"timeline": sched, "idle_s": idle, "concurrent_motion_s": float(both)}
