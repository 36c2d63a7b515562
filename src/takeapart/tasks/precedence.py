"""Object-level precedence: which instances hold which (the lookup table's `held_by`).

Table I orders classes ("screws before the battery module"), but a disassembly expert means the
screws of *this* module before *this* module, and the busbar that joins modules 1 and 2 before
either of them, not before module 3. The lookup table states that as a rule per class
(`held_by: [{class: screw, within_m: 0.0}, {class: busbar, within_m: 0.05}]`); this module
resolves the rule on the instances that perception reports, from their poses and extents:

- an instance's *footprint* is its box seen from above: the convex hull of the eight corners of
  the box (pose `T_world_obj`, full `extent`) projected onto the table plane. An instance with no
  extent estimate is the point under its centre;
- instance p of class C holds instance o when o's row names C in `held_by` and the plan-view
  distance between the two footprints is at most `within_m` (0 when they overlap);
- an instance whose own extent is unknown is held by every instance of the rule's classes: the
  class-level reading, so missing geometry never releases a part early.

Resolution works on perception's ids (the task book's), never on the cell file's, so it holds for
any pack pose, any number of modules and parts revealed later: each scan re-resolves it.

Why geometry and not ids: ids are perception's, assigned per scan from positions; a relation
written against the cell file's ids would need the association between the cell model and the
detections first. The rule written against classes and distances needs nothing but what is seen.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from takeapart.tasks.lookup import LookupTable

#: Slack on `within_m` for footprints that touch exactly (rounding of the projected corners).
TOUCH_TOLERANCE_M = 1e-9


@dataclass(frozen=True)
class Footprint:
    """A convex polygon in the table plane, counter-clockwise (1 vertex for a point)."""

    vertices: np.ndarray  # (n, 2)


def footprint(T_world_obj: np.ndarray, extent: Sequence[float] | None) -> Footprint:
    """The box's plan-view footprint (module docstring); a point when `extent` is None."""
    T = np.asarray(T_world_obj, dtype=float)
    c = T[:3, 3]
    if extent is None:
        return Footprint(c[None, :2].copy())
    half = 0.5 * np.abs(np.asarray(extent, dtype=float).reshape(3))
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    corners = c + (signs * half) @ T[:3, :3].T
    return Footprint(_convex_hull(corners[:, :2]))


def _convex_hull(points: np.ndarray) -> np.ndarray:
    """Andrew's monotone chain, counter-clockwise, without repeated or collinear vertices."""
    pts = np.unique(np.round(points, 12), axis=0)
    if len(pts) <= 2:
        return pts

    def cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    lower: list[np.ndarray] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[np.ndarray] = []
    for p in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def _edges(v: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    if len(v) == 1:
        return [(v[0], v[0])]
    return [(v[i], v[(i + 1) % len(v)]) for i in range(len(v))]


def _point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    L2 = float(ab @ ab)
    t = 0.0 if L2 == 0.0 else min(1.0, max(0.0, float((p - a) @ ab) / L2))
    return float(np.linalg.norm(p - (a + t * ab)))


def _segments_cross(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> bool:
    def orient(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> float:
        return float((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))

    d1, d2 = orient(c, d, a), orient(c, d, b)
    d3, d4 = orient(a, b, c), orient(a, b, d)
    return ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and 0 not in (d1, d2, d3, d4)


def _inside(p: np.ndarray, poly: np.ndarray) -> bool:
    if len(poly) < 3:
        return False
    for a, b in _edges(poly):
        if (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) < 0:
            return False
    return True


def footprint_distance(a: Footprint, b: Footprint) -> float:
    """Plan-view distance between two footprints: 0 when they overlap or touch."""
    P, Q = a.vertices, b.vertices
    if any(_inside(p, Q) for p in P) or any(_inside(q, P) for q in Q):
        return 0.0
    best = np.inf
    for s0, s1 in _edges(P):
        for t0, t1 in _edges(Q):
            if _segments_cross(s0, s1, t0, t1):
                return 0.0
            best = min(
                best,
                _point_segment(s0, t0, t1),
                _point_segment(s1, t0, t1),
                _point_segment(t0, s0, s1),
                _point_segment(t1, s0, s1),
            )
    return float(best)


def held_by_relations(objects: Iterable[Any], table: LookupTable) -> dict[str, frozenset[str]]:
    """For every instance whose class has `held_by` rules: the ids of the instances that hold
    it (module docstring). `objects` are anything with `id`, `label`, `T_world_obj` and an
    optional `extent` (task-book entries, detections with ids). Instances of classes absent
    from the table hold nothing and are held by nothing."""
    objs = list(objects)
    prints = {o.id: footprint(o.T_world_obj, getattr(o, "extent", None)) for o in objs}
    out: dict[str, frozenset[str]] = {}
    for o in objs:
        if o.label not in table:
            continue
        rules = table.row(o.label).held_by
        if not rules:
            continue
        held: set[str] = set()
        known = getattr(o, "extent", None) is not None
        for rule in rules:
            for p in objs:
                if p.id == o.id or p.label != rule.label:
                    continue
                if not known:
                    held.add(p.id)
                    continue
                d = footprint_distance(prints[o.id], prints[p.id])
                if d <= rule.within_m + TOUCH_TOLERANCE_M:
                    held.add(p.id)
        out[o.id] = frozenset(held)
    return out


def unmeetable_precedence(table: LookupTable, tools: Collection[str]) -> list[str]:
    """Why the table's precedence can never be met with these tools, one line per class that
    would wait forever: a class that must wait (by `after` or `held_by`) for a class that no
    robot's tool can remove. Empty when every wait can end."""
    have = set(tools)
    out = []
    for row in table.sorted_rows():
        waits = sorted(set(row.after) | row.held_by_labels)
        for c in waits:
            tool = table.tool(c)
            if tool not in have:
                out.append(
                    f"class {row.label!r} waits for class {c!r}, which needs the tool {tool!r} "
                    f"that no robot carries (robots' tools: {sorted(have)})"
                )
    return out


def relations_dict(relations: Mapping[str, frozenset[str]]) -> dict[str, list[str]]:
    """JSON form: id -> sorted ids that hold it (only instances held by something)."""
    return {k: sorted(v) for k, v in sorted(relations.items()) if v}
