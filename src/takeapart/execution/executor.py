"""Reactive execution of N robots on one simulated clock (the paper's "Online / Reactive
Execution" layer, Algorithm 2 with avoid_collision and replanning).

Each robot has its own controller, fast and exact planning scenes (replicas of the others
driven by their joint states every cycle), collision monitor and planner. Every cycle
(`rate_hz`, 125 Hz by default, UR's control rate class):

1. when the fixed depth camera is due (its `rate_hz`), its frame goes into the workspace map
   (robots and held parts filtered) and every monitor gets the new distance field;
2. each monitor decides: contact -> protective stop, then replan; d_min <= epsilon ->
   avoid_collision (the tool velocity steered by eqs. 8-9, mapped to joint velocities by damped
   least squares) until the near-collision clears, then a controlled stop and a replan from the
   current configuration to the same target;
3. the controllers step and each arm's command is written to its robot interface;
4. the runtime advances its clock one cycle (`Runtime.step`).

The executor sees the cell only through the runtime seam (`takeapart.runtime.interfaces`):
joint states and commands, grippers, the fixed camera's frames, the clock. It never reads
the simulated world's truth; the simulator's contact judge is read by experiments and tests.

Planning costs simulated time: a robot that plans stands still for the planning wall time
(the paper's end-to-end times include planning), while the others keep moving.

Give-up rule (never an endless loop; the paper's deadlock near a singular configuration ends
and is reported): after `max_replans` quick replans a motion waits for its way to clear,
replanning once every `retry_wait_s`, and fails once it has run `blocked_for_s`; it fails when one
avoidance episode lasts longer than `max_avoid_s`, when avoidance drives the arm near a
singularity (condition number of J J^T above `singular_condition`), when a replan finds no path
`max_plan_failures` times in a row (retried every `retry_wait_s`; for as long as
`blocked_for_s` when what stands in the way is the map's, an obstacle nobody knows, which may
leave), or after `timeout_s`.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from takeapart.execution.controller import JointController, Mode
from takeapart.execution.deadlock import DeadlockWatch
from takeapart.execution.held_refit import refit_held_pose
from takeapart.execution.monitor import (
    CollisionMonitor,
    MonitorEvent,
)
from takeapart.execution.reactions import Reactions
from takeapart.execution.records import (
    ArmState,
    GiveUp,
    LoopTimes,
    MotionRecord,
    PlannerFn,
    PlanRequest,
)
from takeapart.execution.trajectory import JointTrajectory
from takeapart.perception.workspace import WorkspaceMap
from takeapart.planning.scene import PlanningScene
from takeapart.planning.sphere_scene import SphereScene
from takeapart.runtime.interfaces import JointCommand, Runtime
from takeapart.world.cell import Cell

__all__ = ["GiveUp", "MotionRecord", "PlanRequest", "PlannerFn", "ReactiveExecutor"]


class ReactiveExecutor(Reactions):
    def __init__(
        self,
        cell: Cell,
        runtime: Runtime,
        planner: PlannerFn,
        wmap: WorkspaceMap | None = None,
        epsilon: float = 0.15,
        give_up: GiveUp | None = None,
        camera: str | None = None,
        count_planning_time: bool = True,
        retreat_s: float = 1.0,
        lookahead_s: float = 0.15,
        avoid_replan_s: float = 1.0,
        map_blind: tuple[str, ...] = (),
        skip_same_frame: bool = True,
    ):
        self.cell, self.runtime, self.planner = cell, runtime, planner
        self.wmap = wmap if wmap is not None else WorkspaceMap(cell)
        self.dt = runtime.dt
        rate_hz = runtime.rate_hz
        self.give_up = give_up if give_up is not None else GiveUp()
        self.count_planning_time = count_planning_time
        self.retreat_s = retreat_s
        self.lookahead_s = lookahead_s
        self.avoid_replan_s = avoid_replan_s
        # robots whose monitors and planners never get the occupancy map (case study II's
        # disturbance: r1 carries an object that the others know only from the camera)
        self.map_blind = frozenset(map_blind)
        self.flee_speed = 0.25  # m/s, the tool's speed when it gets out of an obstacle's way
        self.slow_m = 0.45  # speed and separation monitoring: full speed beyond this
        self.min_speed = 0.25  # and this fraction of it at epsilon
        self.ssm_closing_mps = 0.01  # slower only while the gap shrinks faster than this
        self._ssm_last_d: dict[str, float] = {}  # robot -> its gap to the others last cycle
        self.yield_patience_s = 1.0  # a robot yielded to that stands this long is passed by
        self.hold_s = 1.0  # a held straight motion goes on after this long without closing in
        self.give_up_brake = 2.0  # a stop from avoidance brakes at twice the planned limit
        # the look along the route (`Reactions._route_blocked`): how far ahead, how finely
        self.route_horizon_s = 1.0
        self.route_dt_s = 0.04
        # start coordination (`execution.coordination`): an arm starts a trajectory only
        # when it keeps clear of the other arms' ways (pairs up to `start_slack_s` apart)
        self.coordinate_starts = True
        self.start_sample_s = 0.04
        self.start_slack_s = 1.0
        self.start_recheck_s = 0.1
        self.start_wait_s = 4.0
        self.deadlock = DeadlockWatch()  # two robots that block each other (`deadlock`)
        cams = list(runtime.cameras.values())
        if camera is not None:
            cams = [c for c in cams if c.name == camera]
        self.camera = cams[0] if cams else None
        # the map fast path: a frame identical to the last one integrated, with the same
        # self-filter bodies, changes nothing (last observation wins): it is skipped
        self.skip_same_frame = skip_same_frame
        self._last_integrated: tuple | None = None
        self._next_frame = 0.0
        self._cycle = 0
        self.times = LoopTimes()
        self.events: list[MonitorEvent] = []
        self.log: list[tuple[float, str, str, str]] = []  # (t, robot, event, detail)
        self.records: list[MotionRecord] = []
        # called with the executor after every cycle (recorders for replays and metrics)
        self.step_hooks: list[Callable[[ReactiveExecutor], None]] = []
        self._known: list[str] = []
        self._known_boxes: list = []
        self._held: dict[str, tuple[str, np.ndarray, np.ndarray]] = {}  # robot -> part, size, T
        self.robots: dict[str, ArmState] = {}
        for r in cell.robots:
            fast, exact = SphereScene(cell, r.name), PlanningScene(cell, r.name)
            ctl = JointController(
                runtime.robots[r.name].read().q,
                r.params.lower,
                r.params.upper,
                r.params.velocity_limits,
                r.params.acceleration_limits,
                rate_hz,
            )
            mon = CollisionMonitor(r.name, fast, exact, epsilon)
            self.robots[r.name] = ArmState(r.name, ctl, mon, fast, exact)
        self._sync_replicas()

    @property
    def t(self) -> float:
        """The runtime's clock (s)."""
        return self.runtime.t

    # -- commands -----------------------------------------------------------------------------
    def move(
        self,
        robot: str,
        q_goal: np.ndarray,
        label: str = "",
        stage: str = "pick",
        allowed_region: tuple[np.ndarray, np.ndarray] | None = None,
        goal_states: np.ndarray | None = None,
    ) -> MotionRecord:
        """Plan and execute a motion of `robot` to `q_goal` (asynchronously: call `step`).
        `allowed_region` (lo, hi): a world box whose map voxels this robot ignores for this
        motion (the target's approach volume: the part it is about to take is in the map).
        `goal_states` (n, 6): any of them is the goal (a pose goal's MoveIt-like goal states,
        offered to every plan and replan of the motion)."""
        rt = self.robots[robot]
        lo, hi = allowed_region if allowed_region is not None else (None, None)
        rt.monitor.set_allowed_region(lo, hi)
        if rt.motion is not None and rt.motion.status == "running":
            raise RuntimeError(f"robot {robot} is still executing {rt.motion.label}")
        self._adopt_joint_state(rt)
        rec = MotionRecord(robot, label, np.asarray(q_goal, float).copy(), self.t, stage=stage)
        rec.goal_states = None if goal_states is None else np.array(goal_states, float)
        rt.motion, rt.plan_failures = rec, 0
        self.records.append(rec)
        self._plan(rt, replan=False)
        return rec

    def execute(
        self,
        robot: str,
        traj: JointTrajectory,
        label: str = "",
        allowed_region: tuple[np.ndarray, np.ndarray] | None = None,
        escape: bool = False,
    ) -> MotionRecord:
        """Execute a given trajectory (a short straight approach, say) under the monitor,
        without planning it; a near-collision holds it until the way is clear.
        `allowed_region` as for `move`. `escape=True`: a motion out of a predicted contact
        (a retreat from where a stopped motion left the arm): a predicted contact stops it
        only while the gap still closes, so that it can leave the contact it starts in."""
        rt = self.robots[robot]
        if rt.motion is not None and rt.motion.status == "running":
            raise RuntimeError(f"robot {robot} is still executing {rt.motion.label}")
        self._adopt_joint_state(rt)
        rec = MotionRecord(robot, label, traj.q[-1].copy(), self.t, straight=traj, escape=escape)
        rt.motion, rt.plan_failures = rec, 0
        self.records.append(rec)
        lo, hi = allowed_region if allowed_region is not None else (None, None)
        rt.monitor.set_allowed_region(lo, hi)
        rec.planned_paths.append(traj.q.copy())
        rt.pending_traj, rt.state, rt.busy_until = traj, "planning", self.t
        self._remember_others(rt)
        return rec

    @property
    def known_boxes(self) -> list:
        return list(self._known_boxes)

    def set_known_objects(self, boxes) -> None:
        """Localised objects (e.g. the pack's components) as boxes in every planning scene and
        out of the occupancy map; replaces the previous set."""
        for rt in self.robots.values():
            for name in self._known:
                rt.fast.remove_box(name)
                rt.exact.remove_box(name)
            for b in boxes:
                rt.fast.add_box(b)
                rt.exact.add_box(b)
        self._known = [b.name for b in boxes]
        self._known_boxes = list(boxes)
        self.wmap.set_known_objects(boxes)
        self.scan()  # the map again, at once, without them

    def scan(self) -> None:
        """Integrate a fixed-camera frame now (the monitors' next map)."""
        self._next_frame = self.t
        self._camera_due()

    def grasp(self, robot: str, part: str, size: np.ndarray, T_tcp_part: np.ndarray) -> bool:
        """Close `robot`'s tool; when the gripper then reports a part held, that part (the
        caller's name, its measured size, and the pose in the TCP frame the caller expects it
        in: where perception saw it, relative to the TCP the joint states give) rides in
        every planning scene and is filtered out of the map. Whether the tool holds a part."""
        if not self.runtime.grippers[robot].close():
            return False
        size = np.asarray(size, float)
        T_tcp_part = np.asarray(T_tcp_part, float).copy()
        self._held[robot] = (part, size, T_tcp_part)
        self._scenes_attach(robot, part, size, T_tcp_part)
        return True

    def _scenes_attach(self, robot: str, part: str | None, size=None, T_tcp_part=None) -> None:
        for name, rt in self.robots.items():
            if name == robot:
                for scene in (rt.fast, rt.exact):
                    if part is None:
                        scene.detach()
                    else:
                        scene.attach(part, size, T_tcp_part)
            else:
                for scene in (rt.fast, rt.exact):
                    if part is None:
                        scene.set_replica_attachment(robot, None)
                    else:
                        scene.set_replica_attachment(robot, part, size, T_tcp_part)

    def open_gripper(self, robot: str) -> None:
        """Open `robot`'s tool (before it descends onto a part, or to let one go): what it
        held leaves the planning scenes."""
        self.runtime.grippers[robot].open()
        if self._held.pop(robot, None) is not None:
            self._scenes_attach(robot, None)

    def held(self, robot: str) -> tuple[str, np.ndarray, np.ndarray] | None:
        """(name, size, T_tcp_part) of what `robot` was given to hold and still holds."""
        return self._held.get(robot)

    def held_parts(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """robot -> (size, T_tcp_part) of what it holds (the map's self filter)."""
        return {r: (size, T) for r, (_, size, T) in self._held.items()}

    def _refit_held(self, robot: str) -> bool:
        """Correct the pose of what `robot` holds from the map (`held_refit`): the occupied
        voxels within 8 cm of the held box are what the self filter no longer covers of a
        part that shifted in the tool. Whether the pose was corrected."""
        held = self._held.get(robot)
        if held is None:
            return False
        part, size, T_tcp_part = held
        T_tcp = self.cell.robot(robot).kinematics.fk(self.robots[robot].controller.q)
        T_part = T_tcp @ T_tcp_part
        occ = self.wmap.map.occupied_centers()
        local = (occ - T_part[:3, 3]) @ T_part[:3, :3]
        near = occ[np.all(np.abs(local) <= size / 2 + 0.08, axis=1)]
        if near.shape[0] == 0:
            return False
        slack = self.wmap.map.resolution * np.sqrt(3.0) / 2.0
        v_tcp = (near - T_tcp[:3, 3]) @ T_tcp[:3, :3]
        T_new = refit_held_pose(v_tcp, size, T_tcp_part, slack)
        if T_new is None:
            return False
        moved = float(np.linalg.norm(T_new[:3, 3] - T_tcp_part[:3, 3]))
        turn = float(np.degrees(np.arccos(np.clip(T_new[:3, 0] @ T_tcp_part[:3, 0], -1, 1))))
        self._held[robot] = (part, size, T_new)
        self._scenes_attach(robot, part, size, T_new)
        # the voxels the corrected box explains are the part: freed, as MoveIt frees its
        # model cells (those the camera cannot see again, under the part, would stay)
        n = self.wmap.forget(near)
        self._note(robot, "held_refit", f"{part}: {moved * 100:.1f} cm, {turn:.0f} deg in the "
                                        f"tool; {n} voxels it explains freed")  # fmt: skip
        self.scan()
        return True

    def _check_grippers(self) -> None:
        """A part the gripper no longer holds is lost: out of the scenes, its motion
        stopped (a controlled stop), with the reason, for the caller to find it again."""
        for r, (part, _, _) in list(self._held.items()):
            if self.runtime.grippers[r].holding():
                continue
            self._held.pop(r)
            self._scenes_attach(r, None)
            self.log.append((self.t, r, "part_lost", part))
            self.abort(r, f"part lost: the gripper no longer holds {part}")

    def abort(self, robot: str, reason: str) -> None:
        """End `robot`'s running motion as failed (a controlled stop)."""
        rt = self.robots[robot]
        if rt.motion is not None and rt.motion.status == "running":
            self._fail(rt, reason)

    def busy(self, robot: str | None = None) -> bool:
        rts = self.robots.values() if robot is None else [self.robots[robot]]
        return any(rt.motion is not None and rt.motion.status == "running" for rt in rts)

    def run(self, until: Callable[[], bool] | None = None, max_time: float = 600.0) -> None:
        """Step until no motion runs (or `until()` holds), at most `max_time` simulated s."""
        t_end = self.t + max_time
        while self.t < t_end:
            if until is not None and until():
                return
            if until is None and not self.busy():
                return
            self.step()

    # -- internals ----------------------------------------------------------------------------
    def _joint_states(self) -> dict[str, np.ndarray]:
        return {name: rt.controller.q for name, rt in self.robots.items()}

    def _adopt_joint_state(self, rt: ArmState) -> None:
        """An arm that stands (its controller not moving: idle, or planning, waiting) but is
        not where its controller holds it was moved by something else (a hand-guided move):
        the controller takes the joint states the robot reports (`moved` event); a
        trajectory planned from where it stood is then replanned from here (`_decide`)."""
        if rt.controller.moving:
            return
        q = np.asarray(self.runtime.robots[rt.name].read().q, float)
        gap = float(np.max(np.abs(q - rt.controller.q)))
        if gap > 1e-4:
            rt.controller.q = q.copy()
            rt.controller.qd = np.zeros(6)
            self._note(rt.name, "moved", f"joint states {gap:.3f} rad from the command: taken")

    def _sync_replicas(self) -> None:
        js = self._joint_states()
        for rt in self.robots.values():
            rt.monitor.update_joint_states(js)

    def _note(self, robot: str, event: str, detail: str = "") -> None:
        self.log.append((self.t, robot, event, detail))

    def _plan(self, rt: ArmState, replan: bool) -> None:
        rec = rt.motion
        assert rec is not None
        req = PlanRequest(rt.name, rt.controller.q.copy(), rec.q_goal, replan, rec.stage,
                          self.give_up.max_condition, rec.goal_states)  # fmt: skip
        self._sync_replicas()
        self._remember_others(rt)
        w0 = time.perf_counter()
        traj, reason = self.planner(req, rt.fast, rt.exact)
        wall = time.perf_counter() - w0
        self.times.planning += wall
        rec.planning_wall_s += wall
        rt.busy_until = self.t + (wall if self.count_planning_time else 0.0)
        if traj is None:
            rt.plan_failures += 1
            self._note(rt.name, "plan_failed", reason)
            # something nobody knows (the map) or another arm on its way may leave: wait for
            # the user's time (a moving obstacle parked near the goal: case study II)
            moving = any(o.controller.moving for n, o in self.robots.items() if n != rt.name)
            unknown = ("octomap" in reason or moving) and (
                self.t - rec.t_start <= self.give_up.blocked_for_s
            )
            if rt.plan_failures >= self.give_up.max_plan_failures and not unknown:
                self._fail(rt, f"no path after {rt.plan_failures} attempts: {reason}")
                return
            rt.pending_traj = None
            if "held:" in reason and "octomap" in reason and self._refit_held(rt.name):
                # the held part shifted in the tool: corrected, the next frame maps without it
                rt.state, rt.busy_until = "waiting", self.t + self.give_up.retry_wait_s
                return
            if reason.startswith("start_invalid") and (self._retreat(rt) or self._free_start(rt)):
                return
            rt.state = "waiting"
            rt.busy_until += self.give_up.retry_wait_s
            return
        rt.plan_failures = 0
        if rec.goal_states is not None:
            rec.q_goal = traj.q[-1].copy()  # the goal state this plan ends at
        rec.planned_paths.append(traj.q.copy())
        self._note(rt.name, "replan" if replan else "plan", f"{traj.duration:.2f} s")
        rt.pending_traj, rt.state = traj, "planning"

    def _remember_others(self, rt: ArmState) -> None:
        """What the trajectory being made knows: the other robots where they stand, the map
        as it is (the monitor's margin is for what changed since)."""
        rt.plan_others = {
            n: o.controller.q.copy() for n, o in self.robots.items() if n != rt.name
        }
        rt.monitor.remember_map()

    def _fail(self, rt: ArmState, reason: str) -> None:
        rec = rt.motion
        assert rec is not None
        rec.status, rec.reason, rec.t_end = "failed", reason, self.t
        if rt.controller.moving:
            rt.controller.stop()
        rt.state = "idle"
        self._note(rt.name, "failed", reason)

    def _camera_due(self) -> None:
        if self.camera is None or self.t + 1e-12 < self._next_frame:
            return
        self._next_frame = self.t + 1.0 / self.camera.rate_hz
        times = self.times
        w0 = time.perf_counter()
        frame = self.camera.capture()
        w1 = time.perf_counter()
        times.camera += w1 - w0
        times.frames += 1
        if frame is None:  # an outage: the map (and the monitors') stay as they were
            return
        js = self._joint_states()
        held = self.held_parts()
        key = (
            self.wmap.version,
            self.map_blind,
            tuple(q.tobytes() for q in js.values()),
            tuple((r, s.tobytes(), T.tobytes()) for r, (s, T) in held.items()),
        )
        last = self._last_integrated
        if (
            self.skip_same_frame
            and last is not None
            and last[2] == key
            and (last[0] is frame.depth or np.array_equal(last[0], frame.depth))
            and np.array_equal(last[1], frame.T_world_camera)
        ):
            return  # the same image, the same bodies filtered: the map would not change
        self.wmap.integrate(frame.depth, frame.intrinsics, frame.T_world_camera, js, held)
        self._last_integrated = (frame.depth, frame.T_world_camera, (self.wmap.version, *key[1:]))
        centers = self.wmap.occupied_centers()
        for rt in self.robots.values():
            if rt.name not in self.map_blind:
                rt.monitor.update_map(self.wmap.field, centers, self.wmap.resolution)
        times.integrated += 1
        times.map += time.perf_counter() - w1

    def step(self) -> None:
        """One control cycle: camera, decisions, commands, then the runtime's clock."""
        times = self.times
        self._camera_due()
        w0 = time.perf_counter()
        plan0 = times.planning
        for rt in self.robots.values():
            self._adopt_joint_state(rt)  # an arm that stands: where it really is
        self._sync_replicas()
        if self._held:
            self._check_grippers()
        for rt in self.robots.values():
            self._decide(rt)
        self.deadlock.observe(self)
        dt = self.dt
        t = self.t
        for name, rt in self.robots.items():
            if rt.controller.moving:
                rt.last_moving_t = t
            st = rt.controller.step()
            self.runtime.robots[name].write(JointCommand(st.q))
            rec = rt.motion
            if rec is not None and rec.status == "running":
                rec.q_path.append(st.q.copy())
                rec.t_path.append(t + dt)
        w1 = time.perf_counter()
        times.monitor += (w1 - w0) - (times.planning - plan0)
        self.runtime.step()
        self._cycle += 1
        w2 = time.perf_counter()
        times.judge += w2 - w1
        for hook in self.step_hooks:
            hook(self)
        if self.step_hooks:
            times.recording += time.perf_counter() - w2

    @property
    def modes(self) -> dict[str, Mode]:
        return {n: rt.controller.mode for n, rt in self.robots.items()}
