"""A start state that no planner accepts, freed by a short joint move to a valid state nearby.

MoveIt's planning request adapter `FixStartStateCollision` answers a start state in
collision by sampling states near it (each joint within `jiggle_fraction` of its range,
0.02 by default, up to `max_sampling_attempts`, 100) and prepending the first valid one to
the request. Here such a start is not in contact: it lies inside the planner's margin d_min
(a random cell's arm stood 0.010 m from its own links after a straight move), so every plan
from it fails `start_invalid` and the arm waits for nothing until it gives up.
`free_start_nearby` draws the same neighbourhood and returns the valid sample nearest the
start, with the straight joint segment to it clear of contact all along (the segment may
stay inside d_min near its start, as MoveIt's prepended segment does; it never touches).
The executor follows that segment slowly with its monitor on, then plans again
(`Reactions._free_start`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

JIGGLE_FRACTION = 0.02  # MoveIt's default: of each joint's range
ATTEMPTS = 100  # MoveIt's default max_sampling_attempts
SEGMENT_STEP_RAD = 0.01  # the segment is checked at this joint spacing


def free_start_nearby(
    q: np.ndarray,
    d_total: Callable[[np.ndarray], np.ndarray],
    d_min: float,
    lower: np.ndarray,
    upper: np.ndarray,
    rng: np.random.Generator,
    jiggle_fraction: float = JIGGLE_FRACTION,
    attempts: int = ATTEMPTS,
) -> np.ndarray | None:
    """The valid state (d_total >= d_min, within the limits) nearest `q` (max joint
    difference) of `attempts` drawn uniformly within `jiggle_fraction` of each joint's range,
    whose straight segment from `q` keeps d_total > 0; None when no sample qualifies.
    `d_total` maps (n, 6) configurations to (n,) clearances (the fast scene's)."""
    q = np.asarray(q, dtype=float)
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    half = jiggle_fraction * (upper - lower)
    Q = q + rng.uniform(-half, half, size=(attempts, q.size))
    Q = Q[np.all((Q >= lower) & (Q <= upper), axis=1)]
    if len(Q) == 0:
        return None
    Q = Q[np.asarray(d_total(Q), dtype=float) >= d_min]
    for q_new in Q[np.argsort(np.max(np.abs(Q - q), axis=1))]:
        n = max(2, int(np.ceil(np.max(np.abs(q_new - q)) / SEGMENT_STEP_RAD)) + 1)
        seg = q + np.linspace(0.0, 1.0, n)[:, None] * (q_new - q)
        if float(np.min(d_total(seg))) > 0.0:
            return q_new
    return None
