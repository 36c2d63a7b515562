"""What the cell model says should be there, beside what perception found: the task book's
objects matched to the cell's enabled components by label and position, one to one.

The loop plans only from detections; the model only names what is expected, so that a part
that is never detected is reported (`never detected`, under its cell id) instead of being
silently absent, and so that every object record carries the cell id it stands for.

The match uses each object's first-seen position (where the pack had it, before any task
moved it) and a minimum-cost one-to-one assignment per class (the Hungarian method,
scipy's `linear_sum_assignment`) on the xy distance, with a gate: a pair farther apart than
`gate_m` is no match, and a book object that matches no component keeps its own id.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from takeapart.world.cell import Component

MATCH_GATE_M = 0.10
_FAR = 1e6


def match_components(
    components: Sequence[Component],
    objects: Mapping[str, tuple[str, np.ndarray]],
    gate_m: float = MATCH_GATE_M,
) -> dict[str, str]:
    """object id -> component id, for `objects` = {id: (label, first-seen position)}."""
    out: dict[str, str] = {}
    for label in sorted({c.label for c in components}):
        comps = [c for c in components if c.label == label]
        objs = [(i, np.asarray(p, float)) for i, (lb, p) in objects.items() if lb == label]
        if not comps or not objs:
            continue
        cost = np.array(
            [
                [float(np.linalg.norm(p[:2] - c.T_world_part[:2, 3])) for c in comps]
                for _, p in objs
            ]  # fmt: skip
        )
        rows, cols = linear_sum_assignment(np.where(cost <= gate_m, cost, _FAR))
        for r, c in zip(rows, cols, strict=True):
            if cost[r, c] <= gate_m:
                out[objs[r][0]] = comps[c].id
    return out


def never_detected(components: Sequence[Component], matched: Mapping[str, str]) -> list[str]:
    """The ids of the enabled components that no book object stands for, in the model's
    order."""
    seen = set(matched.values())
    return [c.id for c in components if c.enabled and c.id not in seen]
