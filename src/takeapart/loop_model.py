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

from takeapart.world.cell import Cell, Component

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


PHANTOM_DEPTH_M = 0.01  # a box this deep inside an arm cannot be a part


def outside_the_arms(boxes: Sequence, arms: Sequence[tuple], on_phantom=None) -> list:
    """Split localised boxes into those that can be parts and phantoms: a box that reaches
    more than `PHANTOM_DEPTH_M` into an arm where its joint states put it (an arm link seen
    as a part, or a part's pose gone wrong) is not a part there. As a known object it would
    make the arm's own configuration invalid for every plan (seen with five modules: a
    'seen_leaf_cell_7' through r2's shoulder, every later task `start_invalid`).
    `arms`: (CellRobot, q) pairs; `on_phantom(box)` is told of each phantom. Returns the
    boxes kept."""
    from takeapart.planning.sphere_scene import box_signed_distance

    spheres = []
    for robot, q in arms:
        c, r = robot.geometry.spheres_world(robot.kinematics.link_poses(np.asarray(q, float)))
        spheres.append((c, r))
    kept = []
    for b in boxes:
        deepest = min(
            (float(np.min(box_signed_distance(c, b.T_world_box, b.size) - r)) for c, r in spheres),
            default=np.inf,
        )
        if deepest >= -PHANTOM_DEPTH_M:
            kept.append(b)
        elif on_phantom is not None:
            on_phantom(b)
    return kept


def at_dropoff(cell: Cell, detection) -> bool:
    """Whether a detection lies over a drop-off area (3 cm beyond its edges): a part set
    down already, not one of the pack's."""
    return cell.dropoff_for(np.asarray(detection.position, float), margin=0.03) is not None
