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


FOOTPRINT_PROBES = 9  # probes per side of a detection's footprint
ON_AREA_SHARE = 1 / 3  # the share of a footprint over a drop-off that makes it a set-down part
PLACED_SHARE = 0.3  # the share of a set-down part's footprint that a new detection may cover


def footprint_points(T_world: np.ndarray, extent, n: int = FOOTPRINT_PROBES) -> np.ndarray:
    """(n*n, 2) world xy points spread evenly over a box's footprint (its extent, turned with
    its pose `T_world`); only its centre when it has no extent."""
    T = np.asarray(T_world, float)
    if extent is None:
        return T[:2, 3].reshape(1, 2)
    h = np.asarray(extent, float)[:2] / 2
    u = (np.arange(n) + 0.5) / n * 2 - 1  # cell centres in (-1, 1)
    uu, vv = np.meshgrid(u * h[0], u * h[1], indexing="ij")
    local = np.column_stack([uu.ravel(), vv.ravel()])
    return T[:2, 3] + local @ T[:2, :2].T


def _yaw(T: np.ndarray) -> float:
    return float(np.arctan2(T[1, 0], T[0, 0]))


def share_inside(points: np.ndarray, center, size, yaw: float, margin: float = 0.0) -> float:
    """The share of `points` that lie over the rectangle (`center`, `size`, `yaw`)."""
    c, s = np.cos(yaw), np.sin(yaw)
    d = points - np.asarray(center, float)[:2]
    local = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
    inside = np.all(np.abs(local) <= np.asarray(size, float)[:2] / 2 + margin, axis=1)
    return float(np.mean(inside))


def at_dropoff(cell: Cell, detection, margin: float = 0.03) -> bool:
    """Whether a detection is of a part set down already, not one of the pack's: its centre
    lies over a drop-off area (`margin` beyond its edges) or a good share of its footprint
    does (`ON_AREA_SHARE`; a box whose centre is off a rectangle has less than half of it on
    the rectangle, so "most" would add nothing). A part beside the pack, or two side by side,
    may be seen as one box reaching past the area with its centre off it (five modules:
    boxes 0.45-0.54 m long at the drop-off). The pack's own parts do not reach that far onto
    an area: the self-checks keep the areas clear of the tray."""
    if cell.dropoff_for(np.asarray(detection.position, float), margin=margin) is not None:
        return True
    pts = footprint_points(detection.T_world_obj, detection.extent)
    return any(
        share_inside(pts, d.center, d.size, float(getattr(d, "yaw", 0.0)), margin) >= ON_AREA_SHARE
        for d in cell.dropoffs.values()
    )


def over_placed(detection, placed: Sequence, share: float = PLACED_SHARE) -> bool:
    """Whether a detection lies on a part the loop has set down (a `Box` each): its centre
    on that part's footprint, or its footprint covering more than `share` of that part's.
    Such a detection is the set-down part seen again (often larger, merged with what stands
    beside it), never a part still to take."""
    Td = np.asarray(detection.T_world_obj, float)
    for b in placed:
        T = np.asarray(b.T_world_box, float)
        if share_inside(Td[:2, 3].reshape(1, 2), T[:2, 3], b.size, _yaw(T)) > 0:
            return True
        if detection.extent is not None:
            theirs = footprint_points(T, b.size)
            if share_inside(theirs, Td[:2, 3], detection.extent, _yaw(Td)) > share:
                return True
    return False


def set_down(cell: Cell, detection, placed: Sequence, tracked: Sequence = ()) -> bool:
    """Whether a detection is of a part set down already (`at_dropoff`, `over_placed`): the
    scan leaves it out of the pack's parts. Over an area but on no part set down, and of the
    class of a part lost on the way within that part's search gate (`tracked`: the task
    book's objects), it is the lost part where it fell: it is retaken, not left out (a module
    dropped onto its own area lay across the slot the next module was to go to, unseen as
    a part, and held that set-down and every later one)."""
    if over_placed(detection, placed):
        return True
    if not at_dropoff(cell, detection):
        return False
    p = np.asarray(detection.position, float)[:2]
    return not any(
        o.search_gate_m and o.label == detection.label
        and np.linalg.norm(p - np.asarray(o.position, float)[:2]) <= o.search_gate_m
        for o in tracked
    )  # fmt: skip

