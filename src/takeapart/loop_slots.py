"""The loop's drop-off slots: each area's slots planned once (`tasks.placement.plan_slots`)
after the first scan, each task taking the next free slot of its class.

- An area that cannot hold its class's parts side by side is full (`AreaFull`) before
  anything moves: its message is the reason of every part of that class.
- A part later measured larger than its area's slots, or a part more than the area was
  planned for, replans the area's still-free places around the taken ones (their footprints
  plus the gap count as occupied): a part is never set on another; no room left is
  `AreaFull` for that part alone.
- A task that fails before its part is set down gives its slot back.
- No place lies where a part set down would stand within `BASE_CLEAR_M` of a robot's base or
  shoulder (`clear_of_bases`), in any turn of the arm's first joint.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from takeapart.loop_model import footprint_points, share_inside
from takeapart.planning.sphere_scene import box_signed_distance, set_down_gap_m
from takeapart.reach_checks import sets_down_on_branch
from takeapart.tasks.placement import (
    AreaFull,
    Occupied,
    Slot,
    SlotPlan,
    footprint_of,
    plan_slots,
)
from takeapart.world.cell import Cell

if TYPE_CHECKING:
    from takeapart.robots.tools import Tool
    from takeapart.tasks.lookup import LookupTable


class SlotReach:
    """Which robot reaches which slot (`reach_checks.sets_down_on_branch`), cached per robot,
    slot centre and height: the allocation gives a task only to a robot that reaches a free
    slot of its class, and `DropoffSlots.take` gives that robot such a slot (a random cell's
    leaf cell went to a robot that reached the area's centre but not its first slot, which
    the other vacuum robot reached: 'drop-off out of reach')."""

    def __init__(self, cell: Cell):
        self.cell = cell
        self._cache: dict[tuple, bool] = {}

    def __call__(self, robot: str, slot: Slot, height: float) -> bool:
        key = (robot, *np.round(np.asarray(slot.center, float) * 1e4).astype(int).tolist(),
               round(float(slot.yaw), 4), round(float(height), 4))  # fmt: skip
        if key not in self._cache:
            self._cache[key] = sets_down_on_branch(self.cell.robot(robot), slot, height)
        return self._cache[key]


SIZE_TOLERANCE_M = 0.005  # a part this much larger than its slot's footprint still fits
CLEAR_M = 0.05  # a replan keeps its places this far from what the map holds (its margin)
# a part set down keeps this far from a robot's base and shoulder: the monitor counts the map
# 5 cm nearer than it is and stops at 1 cm, and the part's voxels reach up to one voxel (3 cm)
# past its sides; nearer, the lift-off after the release stops on the part it let go of
BASE_CLEAR_M = 0.09
BASE_TURNS = 24  # turns of the first joint the base and shoulder are swept over


def base_spheres(robot, turns: int = BASE_TURNS) -> tuple[np.ndarray, np.ndarray]:
    """The covering spheres of a robot's base and shoulder (those that the joints past the
    first do not move), swept over `turns` turns of the first joint: (K, 3) centres, (K,)
    radii."""
    kin, geo = robot.kinematics, robot.geometry
    q0 = np.zeros(6)
    c0, r0 = geo.spheres_world(kin.link_poses(q0))
    c1, _ = geo.spheres_world(kin.link_poses(q0 + np.r_[0.0, np.full(5, 0.7)]))
    fixed = np.linalg.norm(c1 - c0, axis=1) < 1e-9
    cs, rs = [], []
    for a in np.linspace(0.0, 2 * np.pi, turns, endpoint=False):
        c, r = geo.spheres_world(kin.link_poses(np.r_[a, np.zeros(5)]))
        cs.append(c[fixed])
        rs.append(r[fixed])
    return np.concatenate(cs), np.concatenate(rs)


def clear_of_bases(cell: Cell, height: float) -> Callable[[Slot], bool]:
    """Whether a place keeps a part of `height` set down there `BASE_CLEAR_M` from every
    robot's base and shoulder (`base_spheres`). Five modules: a place 0.17 m in front of a
    base (0.075 m from its housing) stopped the lift-off after the release at d=0.007."""
    spheres = [base_spheres(r) for r in getattr(cell, "robots", ())]

    def usable(slot: Slot) -> bool:
        c, s = np.cos(slot.yaw), np.sin(slot.yaw)
        T = np.eye(4)
        T[:2, :2] = [[c, -s], [s, c]]
        T[:3, 3] = slot.center + [0.0, 0.0, height / 2]
        size = np.array([*slot.footprint, height])
        return all(
            float(np.min(box_signed_distance(C, T, size) - R)) >= BASE_CLEAR_M
            for C, R in spheres
        )

    return usable


def class_tool(cell: Cell, label: str, table: LookupTable | None = None) -> Tool | None:
    """The tool that sets `label`'s parts down: the lookup table's (default: the built-in
    table) as a robot of the cell carries it, None where none does."""
    robots = getattr(cell, "robots", ())
    if not robots:
        return None
    if table is None:
        from takeapart.tasks.lookup import LookupTable

        table = LookupTable.default(known_tools={r.tool.name for r in robots})
    if label not in table:
        return None
    name = table.tool(label)
    return next((r.tool for r in robots if r.tool.name == name), None)


def class_gap_m(
    cell: Cell,
    label: str,
    sizes: Sequence[np.ndarray],
    count: int | None = None,
    table: LookupTable | None = None,
) -> float:
    """The set-down gap of `label`'s area for `count` parts (default: one per size) of
    `sizes`: with the class's tool (`class_tool`) where the area holds more than one part,
    since the tool then meets its neighbours (`set_down_gap_m`). The one rule that the loop,
    the self-checks and the random cells plan with."""
    n = len(sizes) if count is None else count
    return set_down_gap_m(list(sizes), class_tool(cell, label, table) if n > 1 else None)


class DropoffSlots:
    def __init__(
        self,
        cell: Cell,
        occupied: Occupied,
        gap_m: float | None = None,
        table: LookupTable | None = None,
    ):
        self.cell = cell
        self.occupied = occupied
        self.gap_m = gap_m  # None: each class's set-down gap (`set_down_gap_m`)
        self.table = table  # the lookup table: each class's tool, for its gap (`_gap`)
        self.gaps: dict[str, float] = {}  # label -> the gap its area was planned with
        self.plans: dict[str, SlotPlan] = {}
        self.full: dict[str, str] = {}  # label -> the AreaFull message found at the start
        self.taken: dict[str, dict[int, str]] = {}  # label -> slot index -> task id
        self._slots: dict[str, list[Slot]] = {}  # every slot ever planned, by index
        self._stale: set[str] = set()  # areas whose free places must be planned again
        self.count: dict[str, int] = {}  # label -> how many parts the area was planned for
        self.heights: dict[str, float] = {}  # label -> the tallest part planned for
        self._clear: dict[float, Callable[[Slot], bool]] = {}

    def _usable(self, label: str) -> Callable[[Slot], bool]:
        """The places of `label`'s area clear of the robots' bases (`clear_of_bases`)."""
        h = round(self.heights.get(label, 0.0), 4)
        if h not in self._clear:
            self._clear[h] = clear_of_bases(self.cell, h)
        return self._clear[h]

    def _area(self, label: str):
        d = self.cell.dropoffs.get(label)
        if d is None:
            raise AreaFull(f"no drop-off area for class '{label}'")
        return d.center, d.size, float(getattr(d, "yaw", 0.0))

    def plan(self, label: str, sizes: Sequence[np.ndarray], count: int) -> None:
        """Plan `label`'s area for `count` parts of (at most) the largest of `sizes`; a full
        area is recorded in `full` (the loop fails that class's parts with it)."""
        center, size, yaw = self._area(label)
        gap = self._gap(label, sizes, count)
        self.heights[label] = max(float(np.asarray(s)[2]) for s in sizes)
        try:
            p = plan_slots(label, center, size, list(sizes), count=count, yaw=yaw, gap_m=gap,
                           occupied=self.occupied, usable=self._usable(label))  # fmt: skip
        except AreaFull as exc:
            self.full[label] = str(exc)
            return
        self.plans[label] = p
        self.count[label] = int(count)
        self._slots[label] = list(p.slots)
        self.taken.setdefault(label, {})

    def _gap(self, label: str, sizes: Sequence[np.ndarray], count: int) -> float:
        """The gap between `label`'s parts: the given one, or the set-down's for the largest
        of `sizes` and of what the area was planned with before; for an area of more than
        one part, the set-down's with the class's tool (`class_gap_m`)."""
        gap = self.gap_m
        if gap is None:
            gap = class_gap_m(self.cell, label, sizes, count, self.table)
        self.gaps[label] = max(gap, self.gaps.get(label, 0.0))
        return self.gaps[label]

    def free(self, label: str) -> list[Slot]:
        taken = self.taken.get(label, {})
        live = self.plans[label].slots if label in self.plans else ()
        return [s for s in live if s.index not in taken]

    def take(
        self,
        label: str,
        task_id: str,
        part_size: np.ndarray,
        reaches: Callable[[Slot], bool] | None = None,
    ) -> Slot:
        """The next free slot of `label`'s area for a part of `part_size` (the first that
        `reaches` accepts, where one does: the robot that sets it down reaches it), reserved
        for `task_id`; replans the free places when the part is larger than the slots or
        none is left; raises AreaFull when the area cannot hold it."""
        if label in self.full:
            raise AreaFull(self.full[label])
        if label not in self.plans:  # a class first seen after the start
            self.plan(label, [part_size], 1)
            if label in self.full:
                raise AreaFull(self.full.pop(label))
        fp = footprint_of([part_size])
        free = self.free(label)
        if not free or label in self._stale or np.any(fp > free[0].footprint + SIZE_TOLERANCE_M):
            self._stale.discard(label)
            # room for the parts still to come (this one included), not for every free place
            done = sum(1 for t in self.taken[label].values() if t != "(blocked)")
            self._replan(label, part_size, max(self.count.get(label, 1) - done, 1))
            free = self.free(label)
        s = next((x for x in free if reaches(x)), free[0]) if reaches is not None else free[0]
        self.taken[label][s.index] = task_id
        return s

    def block(self, label: str, task_id: str) -> None:
        """`task_id`'s slot is kept from every part (a set-down there was stopped: something
        stands in it), and the area's free places are planned again."""
        taken = self.taken.get(label, {})
        for k in [k for k, t in taken.items() if t == task_id]:
            taken[k] = "(blocked)"
        self.invalidate(label)

    def give_back(self, label: str, task_id: str) -> None:
        taken = self.taken.get(label, {})
        for k in [k for k, t in taken.items() if t == task_id]:
            del taken[k]

    def invalidate(self, label: str) -> None:
        """Something went wrong at this area (a set-down stopped): its free places are
        planned again, against the map as it is then, before the next part goes there."""
        if label in self.plans:
            self._stale.add(label)

    def taken_slots(self) -> list[Slot]:
        return [self._slots[lb][k] for lb, ks in self.taken.items() for k in ks]

    def _replan(self, label: str, part_size: np.ndarray, need: int) -> None:
        """New free places for `need` parts at least as large as `part_size` and the slots
        planned so far, around the taken slots."""
        center, size, yaw = self._area(label)
        old = self.plans[label]
        sizes = [np.array([*s.footprint, 0.0]) for s in old.slots] + [part_size]
        taken = [self._slots[label][k] for k in self.taken[label]]
        gap = self._gap(label, [part_size], self.count.get(label, 1))

        def occupied(pts: np.ndarray) -> np.ndarray:
            # what the map holds, `CLEAR_M` around (the monitor keeps that far from it)
            hit = np.zeros(len(pts), bool)
            for dx in (-CLEAR_M, 0.0, CLEAR_M):
                for dy in (-CLEAR_M, 0.0, CLEAR_M):
                    hit |= np.asarray(self.occupied(pts + [dx, dy, 0.0]), bool)
            for s in taken:
                c, sn = np.cos(s.yaw), np.sin(s.yaw)
                d = pts[:, :2] - s.center[:2]
                u, v = d @ [c, sn], d @ [-sn, c]
                hit |= (np.abs(u) <= s.footprint[0] / 2 + gap) & (
                    np.abs(v) <= s.footprint[1] / 2 + gap
                )
            return hit

        self.heights[label] = max(self.heights.get(label, 0.0), float(part_size[2]))
        new = plan_slots(label, center, size, sizes, count=need, yaw=yaw, gap_m=gap,
                         occupied=occupied, usable=self._usable(label))  # fmt: skip (AreaFull)
        base = len(self._slots[label])
        renumbered = [Slot(base + i, s.center, s.yaw, s.footprint) for i, s in enumerate(new.slots)]
        self._slots[label] += renumbered
        kept = tuple(self._slots[label][k] for k in self.taken[label])
        self.plans[label] = SlotPlan(label, kept + tuple(renumbered), new.capacity, new.occupied)


def plan_areas(slots: DropoffSlots, book, extents: dict[str, np.ndarray]) -> dict:
    """Plan every drop-off area once for the parts of its class: the count is the larger of
    the parts detected (in `book`) and the parts the cell model has; the sizes are the
    detected `extents` (the model's sizes for a class not yet measured). Returns
    {label: (AreaFull message, ids of the book's parts of that class)} for the full areas."""
    cell = slots.cell
    labels = {o.label for o in book.objects} | {c.label for c in cell.components}
    full = {}
    for label in sorted(labels & set(book.table.labels)):
        objs = [o for o in book.objects if o.label == label]
        model = [c for c in cell.components if c.label == label]
        sizes = [extents[o.id] for o in objs if o.id in extents] or [c.size for c in model]
        if not sizes or label not in cell.dropoffs:
            continue
        slots.plan(label, sizes, max(len(objs), len(model)))
        if label in slots.full and model and len(objs) > len(model):
            # more detected than the model has (a false detection, a part seen twice): the
            # model's count decides whether the area is full; a part beyond the slots fails
            # alone when it comes (AreaFull in `take`), never on top of another
            why = slots.full.pop(label)
            slots.plan(label, sizes, len(model))
            if label in slots.full:
                slots.full[label] = why
        if label in slots.full:
            full[label] = (slots.full[label], [o.id for o in objs])
    return full


def lies_on(slot, objects: Sequence, extents: dict) -> bool:
    """Whether one of `objects` (tracked parts still to take) lies over `slot`'s footprint:
    a part lost on the way onto its area (`set_down`) holds that slot until it is retaken."""
    for o in objects:
        pts = footprint_points(o.T_world_obj, extents.get(o.id))
        if share_inside(pts, slot.center, slot.footprint, slot.yaw) > 0:
            return True
    return False
