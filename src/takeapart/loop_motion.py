"""The loop's short given motions and its way back from a failure (a mixin of
`DisassemblyLoop`).

A straight TCP motion (descent, lift, set-down) is executed under the monitor like any other
trajectory. The monitor holds it while it predicts a contact or a near-collision that closes
in; a hold that lasts (something stands in the way: a part the map sees, an obstacle parked
there) used to last until the loop's 60 s wait ran out, leaving the arm within a centimetre of
the obstacle, a start that no planner accepts (`start_invalid ... tool_link - octomap`), so
that the recovery motion and every later task failed. Now:

- a hold longer than `STRAIGHT_HOLD_S` ends the attempt; the arm backs off straight up by
  `BACKOFF_M` (an escape motion: the monitor lets it leave the contact it starts in, and the
  map is ignored in the tool's column) and the straight motion is made again from there, from
  a valid state, at most `STRAIGHT_RETRIES` times; then it fails with the monitor's reason;
- the failure recovery always gets the arm back to a valid state before it plans home: a
  straight retreat upwards first when the arm stands where a plan cannot start, then the
  planned motion to the observation pose (once more from higher up if that fails), so that
  the following tasks still run;
- a robot at rest whose arm stands in every goal state of another's motion (three robots
  round one pack: the third one's arm, at its observation pose, in the way of a drop-off)
  makes way: of its observation and home configurations, each also turned about the base
  joint by multiples of 45 degrees, it goes to the valid one farthest from the other arm at
  that motion's goal states (its home pose alone was measured still 1 cm from the other
  arm's lift-off there), the motion is asked again, and the robot goes back to its
  observation pose before the next scan. Only a robot that the running code may move does
  (`_movable`: every robot at rest under the paper schedule; under `concurrent` the others'
  own tasks move them).
"""

from __future__ import annotations

import re

import numpy as np

from takeapart.execution.trajectory import JointTrajectory
from takeapart.grasping import FINGER_STANDOFF_M, GRASP_CLEARANCE_M, top_down_grasp
from takeapart.planning.goals import LOOP_GOAL_MARGIN_M
from takeapart.planning.queries import lifted
from takeapart.robots.tcp import tcp_path_length
from takeapart.tasks.placement import AreaFull, place_yaw

STRAIGHT_HOLD_S = 4.0  # a straight motion held this long is retried from higher up
# ... or one that has not moved this long (longer than the start coordination's wait, 4 s,
# before a given straight motion starts all the same)
STALL_S = 8.0
STALL_RAD = 0.01
STRAIGHT_RETRIES = 1
BACKOFF_M = 0.04
ESCAPE_M = 0.15  # the recovery's straight retreat upwards
SLOT_TRIES = 2  # a set-down stopped in its slot is tried once more in a replanned slot
APPROACH_M = 0.10  # pre-grasp height above the part's top face; above the slot likewise
TOOL_COLUMN_M = 0.2  # half width of the tool's column in which an escape ignores the map
# the planner's reason names the nearest pair of a goal in collision (`planning.planner`)
NEAREST_PAIR = re.compile(r"nearest: ([^/\s]+)/\S+ - ([^/\s]+)/\S+ at")


class OutOfReach(RuntimeError):
    """A straight TCP line that the arm cannot follow (no IK, or a joint jump over 0.2 rad
    in a centimetre): raised before anything moves."""

    def __init__(self) -> None:
        super().__init__("straight motion leaves the arm's reach")


class LoopMotions:
    def _straight_traj(self, robot: str, T_to: np.ndarray, speed: float) -> JointTrajectory:
        """A straight TCP path from where the arm is to `T_to` (position interpolated, the
        target's orientation), by IK at every centimetre."""
        r = self.cell.robot(robot)
        q0 = self.ex.robots[robot].controller.q.copy()
        T0 = r.kinematics.fk(q0)
        dist = float(np.linalg.norm(T_to[:3, 3] - T0[:3, 3]))
        n = max(2, int(np.ceil(dist / 0.01)) + 1)
        qs = [q0]
        for s in np.linspace(0, 1, n)[1:]:
            T = T_to.copy()
            T[:3, 3] = (1 - s) * T0[:3, 3] + s * T_to[:3, 3]
            q = r.ik.solve_nearest(T, qs[-1])
            if q is None or np.max(np.abs(q - qs[-1])) > 0.2:
                raise OutOfReach()
            qs.append(q)
        t = np.linspace(0.0, max(dist / speed, 0.2), n)
        return JointTrajectory.from_positions(t, np.asarray(qs))

    def _note_motion(self, rec, m, path: bool = True) -> None:
        """A motion into its task's record (`rec` None: a motion of no task, kept in
        `view_motions`)."""
        if rec is None:
            self.view_motions.append(m)
            return
        rec.motions.append(m)
        if path:
            rec.path_length_m += tcp_path_length(self.cell.robot(m.robot), np.asarray(m.q_path))

    def _held_too_long(self, robot: str, progress: dict) -> bool:
        """Whether `robot`'s straight motion has been held `STRAIGHT_HOLD_S` at a stretch, or
        has not moved for `STALL_S` (held and resumed over and over: a near-collision that
        is not threatening lets the motion go on after a second, and the next cycle holds
        it again, each time after a few millimetres; measured on a random cell, 33 s of
        that at one place). `progress` holds the motion's end configuration, the least
        distance to it so far (joint space, max-norm) and when that was last bettered by
        `STALL_RAD`."""
        rt = self.ex.robots[robot]
        if rt.state == "holding" and self.ex.t - rt.avoid_since > STRAIGHT_HOLD_S:
            return True
        d = float(np.max(np.abs(rt.controller.q - progress["end"])))
        if d < progress["d"] - STALL_RAD:
            progress["d"], progress["t"] = d, self.ex.t
            return False
        return self.ex.t - progress["t"] > STALL_S

    def _straight_once(self, robot, T_to, rec, region, speed, escape: bool = False):
        traj = self._straight_traj(robot, T_to, speed)
        m = self.ex.execute(robot, traj, "escape" if escape else "straight",
                            allowed_region=region, escape=escape)  # fmt: skip
        budget = traj.duration + 30.0
        progress = {"end": traj.q[-1], "d": np.inf, "t": self.ex.t}
        self._run(lambda: not self.ex.busy(robot) or self._held_too_long(robot, progress),
                  budget)  # fmt: skip
        if self.ex.busy(robot):
            held = self._held_too_long(robot, progress)
            t_held = max(STRAIGHT_HOLD_S, self.ex.t - progress["t"])
            why, t = ("held", t_held) if held else ("not done", budget)
            self.ex.abort(robot, f"{why} after {t:.0f} s: {self._last_stop(robot)}")
        self._note_motion(rec, m)
        return m

    def _last_stop(self, robot: str) -> str:
        """The executor's latest stop or hold note for `robot` (what held it)."""
        for _, r, ev, detail in reversed(self.ex.log):
            if r == robot and ev in ("stop", "hold", "near_collision"):
                return f"{ev}: {detail}"
        return "no stop noted"

    def _straight(self, robot, T_to, rec, region=None, speed: float = 0.05) -> None:
        """A short straight TCP motion (descent, lift, set-down) that either finishes, or is
        retried from a backed-off valid state, or fails with the monitor's reason."""
        for attempt in range(STRAIGHT_RETRIES + 1):
            m = self._straight_once(robot, T_to, rec, region, speed)
            if m.status == "done":
                return
            if attempt == STRAIGHT_RETRIES or "part lost" in m.reason:
                raise RuntimeError(
                    f"straight motion: {m.reason} ({STRAIGHT_RETRIES} retries from higher up)"
                )
            self._event(robot, "straight_retry", f"{m.reason}; backing off {BACKOFF_M} m")
            self._escape_up(robot, rec, BACKOFF_M)

    def _lift(self, robot, T_grasp, heights, rec, region) -> None:
        """The lift off the source with the part: straight up by the first of `heights`
        that the arm reaches along the whole line (a part at the edge of the arm's reach has
        IK at its pre-grasp, APPROACH_M up, but not 0.15 m up: the wrist would leave the
        sphere the upper arm and forearm span; measured on a random cell)."""
        for k, h in enumerate(heights):
            try:
                self._straight(robot, lifted(T_grasp, h), rec, region)
                return
            except OutOfReach:
                if k == len(heights) - 1:
                    raise
                self._event(robot, "lift_lower", f"{h:.2f} m up is out of reach")

    @staticmethod
    def _slot_poses(T_grasp: np.ndarray, sl, size: np.ndarray) -> list[np.ndarray]:
        """[above the slot, at it]: the TCP poses of a set-down of a part grasped at
        `T_grasp`, turned to the slot's yaw (or yaw + pi, whichever needs less wrist turn)."""
        yaw_now = float(np.arctan2(T_grasp[1, 0], T_grasp[0, 0]))
        turn = place_yaw(sl.yaw, yaw_now) - yaw_now
        c, s = np.cos(turn), np.sin(turn)
        T_place = np.eye(4)
        T_place[:3, :3] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ T_grasp[:3, :3]
        T_place[:3, 3] = sl.center + [0.0, 0.0, size[2] + GRASP_CLEARANCE_M]  # top face + lift
        return [lifted(T_place, APPROACH_M), T_place]

    def _pick_poses(self, task_id: str, robot: str) -> list[np.ndarray]:
        """[pre-grasp, grasp]: the TCP poses of the task's pick, from its detection (the
        grasp's x axis along the part's long side)."""
        obj = self.book.get(task_id)
        size = self.extents.get(task_id, np.full(3, 0.05))
        T_grasp = top_down_grasp(obj.T_world_obj, size)
        # the fingers close on the part from just above it: on a thin part lying on the tray
        # floor (a busbar, 8 mm) the finger tips would otherwise reach the floor
        if self.cell.robot(robot).tool.grasp == "fingers":
            T_grasp[2, 3] += FINGER_STANDOFF_M
        return [lifted(T_grasp, APPROACH_M), T_grasp]

    def _held_corrected(self, robot: str, T_tcp: np.ndarray, T_tcp_part0: np.ndarray) -> np.ndarray:
        """The TCP pose that puts the held part where `T_tcp` would have put it at its grasp
        pose `T_tcp_part0`: `T_tcp` itself while the part has not moved in the tool; after a
        refit of a slip (`ReactiveExecutor._refit_held`: an in-plane shift and a turn about the
        tool's z axis) the tool goes that much the other way, and the part lands in its slot
        rather than 1-3 cm towards its neighbour (a slipped module's descent was held 5 mm
        from the next one's, and the task failed with its area full)."""
        held = self.ex.held(robot)
        if held is None or np.array_equal(held[2], T_tcp_part0):
            return T_tcp
        return T_tcp @ T_tcp_part0 @ np.linalg.inv(held[2])

    def _descend(self, robot, task_id, T_plain, T_tcp_part, rec, surface) -> None:
        """The straight set-down to `T_plain` corrected for where the part sits in the tool
        now (`_held_corrected`). Where a correction found during the carry turns the wrist
        beyond what a straight descent from above the slot reaches, the part is set down
        uncorrected, as before the slip was found (slip trial 85 failed there)."""
        T_place = self._held_corrected(robot, T_plain, T_tcp_part)
        try:
            self._straight(robot, T_place, rec, surface)
        except OutOfReach:
            if T_place is T_plain:
                raise
            self._event(robot, "held_correction_skipped", f"{task_id}: out of reach")
            self._straight(robot, T_plain, rec, surface)

    def _set_down(self, robot, task_id, label, sl, T_grasp, size, rec, T_tcp_part):
        """Carry the held part above its slot and set it down there, turned to the slot's yaw
        (or the slot's yaw + pi, whichever needs less wrist turn) about the tool's z axis,
        where it sits in the tool now (`_held_corrected`, again after the carry, during which
        a slip may have been found). A set-down that the monitor stops (something stands in
        the slot) backs off above the slot, keeps that slot from every part, and tries once
        more in a slot replanned against the map; returns (the slot, the pose above it, its
        lift-off region)."""
        for k in range(SLOT_TRIES):
            slot = sl.center
            poses = self._slot_poses(T_grasp, sl, size)
            T_above, T_place = (self._held_corrected(robot, T, T_tcp_part) for T in poses)
            # the slot's work volume, reserved before the arm goes there (`loop_schedule`)
            self._reserve_place(robot, task_id, [T_above, T_place], rec)
            q_now = self.ex.robots[robot].controller.q
            self._move_to_pose(robot, T_above, q_now, f"{task_id}: to drop-off", "place", rec,
                               "drop-off out of reach")  # fmt: skip
            # the set-down ignores the map only at the area's surface (what stands in the slot
            # stops it); the lift-off in the whole column (the part just let go of is in it)
            hs = 0.5 * np.max(size[:2]) + 0.04
            slot_region = (slot - [hs, hs, 0.05], slot + [hs, hs, APPROACH_M + 0.25])
            T_plain = poses[1]  # corrected again in `_descend`: the carry may have found a slip
            surface = (slot - [hs, hs, 0.05], slot + [hs, hs, 0.01])
            try:
                self._descend(robot, task_id, T_plain, T_tcp_part, rec, surface)
                return sl, T_above, slot_region
            except RuntimeError as exc:
                if k == SLOT_TRIES - 1 or isinstance(exc, OutOfReach):
                    raise
                self._event(robot, "slot_blocked", f"{label} slot {sl.index}: {exc}")
                self._escape_up(robot, rec, APPROACH_M)
                self.slots.block(label, task_id)
                try:
                    sl = self.slots.take(label, task_id, size,
                                         self._reaches_slot(robot, label, task_id))
                except AreaFull as full:
                    raise RuntimeError(f"{exc}; no other slot: {full}") from None
                self.slot_of[task_id] = (label, sl)
                self.book = self.book.fail(task_id, "set-down blocked").start(
                    task_id, robot, self._dest_pose(sl, size)
                )
        raise AssertionError("unreachable")

    def _tool_column(self, robot: str) -> tuple[np.ndarray, np.ndarray]:
        p = self.cell.robot(robot).kinematics.fk(self.ex.robots[robot].controller.q)[:3, 3]
        h = TOOL_COLUMN_M
        return p - [h, h, 0.1], p + [h, h, ESCAPE_M + 0.3]

    def _escape_up(self, robot: str, rec, rise: float) -> bool:
        """Straight up by `rise` (less where the arm cannot reach it), as an escape motion in
        the tool's column; whether the arm moved up."""
        T = self.cell.robot(robot).kinematics.fk(self.ex.robots[robot].controller.q)
        for h in (rise, rise / 2):
            T_up = T.copy()
            T_up[2, 3] += h
            try:
                m = self._straight_once(robot, T_up, rec, self._tool_column(robot), 0.05,
                                        escape=True)  # fmt: skip
            except RuntimeError:
                continue
            if m.status == "done":
                return True
        return False

    def _start_valid(self, robot: str) -> bool:
        """Whether a plan can start where the arm stands (the loop's goal margin in its
        scene, the map included)."""
        rt = self.ex.robots[robot]
        rt.monitor.set_allowed_region(None, None)
        self.ex.scan()  # the map as it is now (a part just let go of is in it)
        d = float(rt.fast.distances_batch(rt.controller.q).d_total[0])
        return d > LOOP_GOAL_MARGIN_M

    def _recover(self, robot: str, rec) -> None:
        """Get the arm back to its observation pose after a failed task, from wherever the
        failure left it: the gripper opened, a straight retreat upwards first when no plan can
        start there, then the planned motion home (once more from higher up if that fails)."""
        self.ex.open_gripper(robot)  # the gripper opens: whatever it still holds stays here
        r = self.cell.robot(robot)
        for k in range(2):
            if not self._start_valid(robot):
                up = self._escape_up(robot, rec, ESCAPE_M)
                self._event(robot, "escape", "up" if up else "no straight way up")
            m = self.ex.move(robot, r.observation, "recover", stage="pick")
            self._wait(robot, 120.0)
            self._note_motion(rec, m, path=False)
            if m.status == "done":
                return
            self._event(robot, "recover_failed", m.reason)
            if k == 0:
                self._escape_up(robot, rec, ESCAPE_M)

    # -- making way -----------------------------------------------------------------------------
    def _blocking_robot(self, robot: str, reason: str) -> str | None:
        """The robot at rest, movable now, whose arm the planner names as nearest in a goal
        in collision of `robot`'s motion, or None."""
        m = NEAREST_PAIR.search(reason) if "goal_in_collision" in reason else None
        if m is None:
            return None
        names = {r.name for r in self.cell.robots}
        movable = self._movable()
        for who in m.groups():
            if who != robot and who in names and who in movable and not self.ex.busy(who):
                return who
        return None

    def _way_out(self, robot: str, other: str, goals: np.ndarray) -> np.ndarray | None:
        """Where `robot` (at rest) stands farthest from `other`'s arm at its `goals` (n, 6):
        of the candidates in the module docstring, the valid one (the loop's goal margin from
        the static cell and the map) whose least distance to `other` over the goals is
        largest; None when none is valid."""
        r = self.cell.robot(robot)
        turns = np.radians(np.arange(-135.0, 181.0, 45.0))
        cands = []
        for q0 in (r.observation, r.home):
            for t in turns:
                q = np.asarray(q0, float).copy()
                q[0] += t
                if r.kinematics.within_limits(q):
                    cands.append(q)
        Q = np.array(cands)
        scene = self.ex.robots[robot].fast
        q_other = self.ex.robots[other].controller.q.copy()
        d = np.full(len(Q), np.inf)
        free = None  # clear of the static cell, itself and the map: the same for every goal
        try:
            for g in np.atleast_2d(goals):
                scene.set_joint_state(other, g)
                b = scene.distances_batch(Q)
                d = np.minimum(d, b.d_robot)
                if free is None:
                    clear = np.minimum(np.minimum(b.d_static, b.d_self), b.d_map)
                    free = clear > LOOP_GOAL_MARGIN_M
        finally:
            scene.set_joint_state(other, q_other)
        if not free.any():
            return None
        return Q[int(np.argmax(np.where(free, d, -np.inf)))]

    def _make_way(self, robot: str, other: str, goals: np.ndarray, why: str) -> bool:
        """`robot` (at rest) out of `other`'s way (`_way_out`); whether it got there."""
        q = self._way_out(robot, other, goals)
        if q is None:
            self._event(robot, "make_way_failed", "no valid place out of the way")
            return False
        m = self._move_at_rest(robot, q, "make way")
        if m.status != "done":
            self._event(robot, "make_way_failed", m.reason)
            return False
        self._made_way.add(robot)
        self._event(robot, "make_way", why)
        return True

    def _back_from_making_way(self) -> None:
        """The robots that made way back to their observation poses (before a scan)."""
        for robot in sorted(self._made_way):
            if self.ex.busy(robot) or robot not in self._movable():
                continue
            m = self._move_at_rest(robot, self.cell.robot(robot).observation,
                                   "back to observation")  # fmt: skip
            if m.status == "done":
                self._made_way.discard(robot)
            else:
                self._event(robot, "recover_failed", m.reason)

    def _move_at_rest(self, robot: str, q: np.ndarray, label: str):
        """A planned motion of a robot in no task (kept in `view_motions`), waited for."""
        m = self.ex.move(robot, q, label, stage="pick")
        self._wait(robot, 120.0)
        self._note_motion(None, m, path=False)
        return m
