"""A dense re-check of a path against the exact coal `PlanningScene` (about 1 ms a state): for
tests, metrics and the command line, not the planner's inner loop (that is the certified
check of `takeapart.planning.validity`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from takeapart.planning.reach import densify
from takeapart.planning.scene import PlanningScene


@dataclass(frozen=True)
class ExactCheck:
    """A dense exact re-check: the minimum d_total (m) over the checked states, where, and
    the step used (the exact clearance between states is at least min - step / 2)."""

    valid: bool
    min_clearance_m: float
    argmin: int
    n_states: int
    step_m: float
    nearest: str


def exact_path_clearance(
    scene: PlanningScene,
    path: np.ndarray,
    R: np.ndarray,
    step_m: float = 0.01,
    d_min: float = 0.0,
) -> ExactCheck:
    """Check every state of the path densified to `step_m` against the exact coal scene."""
    Q = densify(path, R, step_m)
    best, arg, nearest = np.inf, -1, ""
    for i, q in enumerate(Q):
        d = scene.distances(q)
        if d.d_total < best:
            best, arg = d.d_total, i
            nearest = "" if d.nearest is None else f"{d.nearest.a} - {d.nearest.b}"
    return ExactCheck(bool(best >= d_min), float(best), arg, len(Q), step_m, nearest)
