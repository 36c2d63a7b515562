"""Another viewpoint before a part is given up (a mixin of `DisassemblyLoop`).

A part of the cell model that no scan has detected yet, or a task that failed with
"nothing to grasp under the pre-grasp" (the part was only partly seen, its pose is off), gets
a re-scan from another viewpoint: an eye-in-hand robot moves (a planned motion under the
monitor, like any other) to one of its alternative camera poses
(`perception.viewpoints`: the same look-at point, the camera carried about it), the cell is
scanned, and the robot goes back to its observation pose. The viewpoints nearest the part
are tried first, each at most once per run, and at most `max_extra_scans` per run.
"""

from __future__ import annotations

import numpy as np

from takeapart.loop_model import never_detected, outside_the_arms
from takeapart.perception.plausibility import (
    class_sizes,
    implausible,
    one_class_per_place,
    one_part_per_place,
)
from takeapart.perception.viewpoints import Viewpoint, axis_hit, viewpoints
from takeapart.planning.goals import LOOP_GOAL_MARGIN_M
from takeapart.world.cell import Box

MAX_EXTRA_SCANS = 4


class LoopViews:
    def _plausible(self, dets: list) -> list:
        """The detections that can be parts of the pack, one class per place
        (`perception.plausibility`); each other one is an event."""
        if getattr(self, "_class_sizes", None) is None:
            self._class_sizes = class_sizes(self.cell.components)
        T_pack = getattr(self.cell, "T_world_pack", None)
        base = -np.inf if T_pack is None else float(np.asarray(T_pack, float)[2, 3])
        keep = []
        for d in dets:
            why = implausible(d, self._class_sizes, base)
            if why is None:
                keep.append(d)
            else:
                self._event("", "implausible", why)
        one = one_class_per_place(keep)
        for d in keep:
            if not any(d is k for k in one):
                self._event("", "implausible", f"{d.label} at {np.round(d.position, 3).tolist()}"
                                               " is another class's part seen again")  # fmt: skip
        parts = one_part_per_place(one, self._class_sizes)
        for d in one:
            if not any(d is k for k in parts):
                self._event("", "implausible", f"{d.label} at {np.round(d.position, 3).tolist()}"
                                               " is a piece of another seen again")  # fmt: skip
        return parts

    def _outside_arms(self, dets: list, arms: list) -> list:
        """The detections whose measured box does not reach into an arm where its joint
        states put it (`loop_model.outside_the_arms`): an arm's link seen as a module became
        a task that no robot could reach and that held every later class back ("left
        pending"); the book keeps what earlier scans saw of a part an arm stands over."""
        boxes = [
            Box(str(i), d.T_world_obj, np.full(3, 0.05) if d.extent is None else d.extent)
            for i, d in enumerate(dets)
        ]

        def told(b) -> None:
            d = dets[int(b.name)]
            self._event("", "phantom", f"{d.label} at {np.round(d.position, 3).tolist()}")

        kept = {b.name for b in outside_the_arms(boxes, arms, told)}
        return [d for i, d in enumerate(dets) if str(i) in kept]

    def _look_at_point(self, robot) -> np.ndarray:
        """The point the alternatives look at: the pack's origin when the cell names one,
        else where the observation camera's optical axis meets the table (z = 0)."""
        T_pack = getattr(self.cell, "T_world_pack", None)
        if T_pack is not None:
            return np.asarray(T_pack, float)[:3, 3]
        return axis_hit(robot.observation_camera_pose)

    def _all_viewpoints(self, at: np.ndarray | None = None) -> list[tuple[str, Viewpoint]]:
        """Every robot's reachable viewpoints about the pack (`_look_at_point`), or, `at` a
        point given, aimed at it (`viewpoints(..., aim=True)`, named for the point)."""
        key = None if at is None else tuple(np.round(np.asarray(at, float), 2))
        if key in self._views_at:
            return self._views_at[key]
        views = []
        for r in self.cell.robots:
            if r.camera is None or r.observation_camera_pose is None:
                continue
            scene = self.ex.robots[r.name].fast

            def valid(q, scene=scene) -> bool:
                return float(scene.distances_batch(q).d_total[0]) > LOOP_GOAL_MARGIN_M

            if at is None:
                views += [(r.name, v) for v in viewpoints(r, valid, self._look_at_point(r))]
                continue
            where = f" at ({key[0]:.2f}, {key[1]:.2f})"
            views += [(r.name, Viewpoint(v.name + where, v.T_world_camera, v.q))
                      for v in viewpoints(r, valid, np.asarray(at, float), aim=True)]  # fmt: skip
        self._views_at[key] = views
        return views

    def _next_viewpoint(self, near: np.ndarray, aim: bool = False) -> tuple[str, Viewpoint] | None:
        """The untried viewpoint whose camera is nearest `near`; with `aim`, those that look
        at `near` first (a part lost on the way, away from where the scans look)."""
        movable = self._movable()  # under the concurrent schedule: not an arm at work
        for views in ([self._all_viewpoints(near)] if aim else []) + [self._all_viewpoints()]:
            left = [(rb, v) for rb, v in views if (rb, v.name) not in self._tried and rb in movable]
            if left:
                return min(left, key=lambda rv: float(np.linalg.norm(rv[1].T_world_camera[:3, 3]
                                                                     - near)))  # fmt: skip
        return None

    def rescan_from_another_viewpoint(self, near: np.ndarray, why: str, aim: bool = False) -> bool:
        """Move an eye-in-hand robot to the next viewpoint (with `aim`, one that looks at
        `near` first), scan there, come back; whether a scan was made (False once the bound
        or the viewpoints are used up)."""
        if self.extra_scans >= self.max_extra_scans:
            return False
        pick = self._next_viewpoint(np.asarray(near, float), aim)
        if pick is None:
            return False
        robot, vp = pick
        self._tried.add((robot, vp.name))
        self._event(robot, "viewpoint", f"{vp.name} for {why}")
        m = self.ex.move(robot, vp.q, f"viewpoint {vp.name}", stage="pick")
        self._wait(robot, 120.0)
        self.view_motions.append(m)
        self.extra_scans += 1  # a try counts, whether or not the arm got there
        if m.status == "done":
            before = set(self.book.ids)
            self.scan()
            new = sorted(set(self.book.ids) - before)
            self._event(robot, "rescan", f"from {vp.name}: new {', '.join(new) or 'none'}")
        else:
            self._event(robot, "viewpoint_failed", f"{vp.name}: {m.reason}")
        back = self.ex.move(robot, self.cell.robot(robot).observation, "back from viewpoint")
        self._wait(robot, 120.0)
        self.view_motions.append(back)
        if back.status != "done":
            self._recover(robot, None)
        return True

    def rescan_for_missing(self) -> bool:
        """One re-scan for the first model component not detected yet (the loop calls it
        when no task is left to release); whether a scan was made."""
        missing = never_detected(self.cell.components, self.cell_ids)
        labels = set(self.table.labels) - set(self.slots.full)  # a full area: no use
        missing = [c for c in self.cell.components if c.id in missing and c.label in labels]
        if not missing:
            return False
        c = missing[0]
        return self.rescan_from_another_viewpoint(c.T_world_part[:3, 3], f"{c.id} (not seen)")
