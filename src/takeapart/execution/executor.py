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
3. the controllers step and the simulated world takes the new joint states;
4. the simulated world reports real contacts (every `contact_check_every` cycles): the judge.

Planning costs simulated time: a robot that plans stands still for the planning wall time
(the paper's end-to-end times include planning), while the others keep moving.

Give-up rule (never an endless loop; the paper's deadlock near a singular configuration ends
and is reported): a motion fails when it needed more than `max_replans` replans, when one
avoidance episode lasts longer than `max_avoid_s`, when avoidance drives the arm near a
singularity (condition number of J J^T above `singular_condition`), when a replan finds no path
`max_plan_failures` times in a row (retried every `retry_wait_s`), or after `timeout_s`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from takeapart.execution.avoidance import dls_joint_velocity, steer
from takeapart.execution.controller import JointController, Mode
from takeapart.execution.monitor import (
    CLEAR,
    CONTACT,
    NEAR,
    CollisionMonitor,
    Decision,
    MonitorEvent,
)
from takeapart.execution.trajectory import JointTrajectory
from takeapart.perception.workspace import WorkspaceMap
from takeapart.planning.scene import PlanningScene
from takeapart.planning.sphere_scene import SphereScene
from takeapart.world.cell import Cell
from takeapart.world.obstacles import ScriptedObstacle
from takeapart.world.sim import SimulatedCell


@dataclass(frozen=True)
class PlanRequest:
    robot: str
    q_start: np.ndarray
    q_goal: np.ndarray
    replan: bool  # False for the first plan of a motion
    stage: str = "pick"  # which TP-GMM guides it: pick or place


# A planner: (request, fast scene, exact scene) -> (trajectory or None, reason)
PlannerFn = Callable[[PlanRequest, SphereScene, PlanningScene], tuple[JointTrajectory | None, str]]


@dataclass(frozen=True)
class GiveUp:
    max_replans: int = 15
    max_avoid_s: float = 4.0
    singular_condition: float = 1e4
    max_plan_failures: int = 10
    retry_wait_s: float = 1.0
    timeout_s: float = 120.0


@dataclass
class MotionRecord:
    """What one motion did (for metrics, reports and replays)."""

    robot: str
    label: str
    q_goal: np.ndarray
    t_start: float
    stage: str = "pick"
    t_end: float | None = None
    status: str = "running"  # running, done, failed
    reason: str = ""
    replans: int = 0
    yield_replans: int = 0  # replans after yielding to another robot
    near_collisions: int = 0
    contacts_predicted: int = 0
    planning_wall_s: float = 0.0
    q_path: list[np.ndarray] = field(default_factory=list)
    t_path: list[float] = field(default_factory=list)
    planned_paths: list[np.ndarray] = field(default_factory=list)
    straight: JointTrajectory | None = None  # a given (not planned) trajectory: `execute`


@dataclass
class _Runtime:
    name: str
    controller: JointController
    monitor: CollisionMonitor
    fast: SphereScene
    exact: PlanningScene
    state: str = "idle"  # idle, planning, executing, avoiding, stopping, waiting
    motion: MotionRecord | None = None
    busy_until: float = 0.0
    pending_traj: JointTrajectory | None = None
    avoid_since: float = 0.0
    plan_failures: int = 0
    last_d: float = float("inf")  # the near-collision distance of the previous cycle
    prev_d: float = float("inf")
    # the other robots' joint states when this robot's current trajectory was made
    plan_others: dict = field(default_factory=dict)
    yield_to: str = ""  # the robot this one yields to, while yielding
    last_moving_t: float = 0.0  # when its controller last moved


class ReactiveExecutor:
    def __init__(
        self,
        cell: Cell,
        sim: SimulatedCell,
        planner: PlannerFn,
        wmap: WorkspaceMap | None = None,
        epsilon: float = 0.15,
        rate_hz: float = 125.0,
        give_up: GiveUp = GiveUp(),
        contact_check_every: int = 1,
        camera: str | None = None,
        count_planning_time: bool = True,
        retreat_s: float = 1.0,
        lookahead_s: float = 0.15,
        avoid_replan_s: float = 1.0,
        map_blind: tuple[str, ...] = (),
    ):
        self.cell, self.sim, self.planner = cell, sim, planner
        self.wmap = wmap if wmap is not None else WorkspaceMap(cell)
        self.dt = 1.0 / rate_hz
        self.t = 0.0
        self.give_up = give_up
        self.contact_check_every = contact_check_every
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
        self.yield_patience_s = 1.0  # a robot yielded to that stands this long is passed by
        self.hold_s = 1.0  # a held straight motion goes on after this long without closing in
        self.give_up_brake = 2.0  # a stop from avoidance brakes at twice the planned limit
        cams = cell.cameras if camera is None else [c for c in cell.cameras if c.name == camera]
        self.camera = cams[0] if cams else None
        self._next_frame = 0.0
        self._cycle = 0
        self.events: list[MonitorEvent] = []
        self.log: list[tuple[float, str, str, str]] = []  # (t, robot, event, detail)
        self.real_contacts: list[tuple[float, str, str, float]] = []
        self.min_separation = np.inf
        self.records: list[MotionRecord] = []
        self.obstacles: list[ScriptedObstacle] = []
        # called with the executor after every cycle (recorders for replays and metrics)
        self.step_hooks: list[Callable[[ReactiveExecutor], None]] = []
        self._known: list[str] = []
        self._known_boxes: list = []
        self.robots: dict[str, _Runtime] = {}
        for r in cell.robots:
            fast, exact = SphereScene(cell, r.name), PlanningScene(cell, r.name)
            ctl = JointController(
                sim.joint_positions(r.name),
                r.params.lower,
                r.params.upper,
                r.params.velocity_limits,
                r.params.acceleration_limits,
                rate_hz,
            )
            mon = CollisionMonitor(r.name, fast, exact, epsilon)
            self.robots[r.name] = _Runtime(r.name, ctl, mon, fast, exact)
        self._sync_replicas()

    # -- commands -----------------------------------------------------------------------------
    def move(
        self,
        robot: str,
        q_goal: np.ndarray,
        label: str = "",
        stage: str = "pick",
        allowed_region: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> MotionRecord:
        """Plan and execute a motion of `robot` to `q_goal` (asynchronously: call `step`).
        `allowed_region` (lo, hi): a world box whose map voxels this robot ignores for this
        motion (the target's approach volume: the part it is about to take is in the map)."""
        rt = self.robots[robot]
        lo, hi = allowed_region if allowed_region is not None else (None, None)
        rt.monitor.set_allowed_region(lo, hi)
        if rt.motion is not None and rt.motion.status == "running":
            raise RuntimeError(f"robot {robot} is still executing {rt.motion.label}")
        rec = MotionRecord(robot, label, np.asarray(q_goal, float).copy(), self.t, stage=stage)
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
    ) -> MotionRecord:
        """Execute a given trajectory (a short straight approach, say) under the monitor,
        without planning it; a near-collision replans to its last configuration.
        `allowed_region` as for `move`."""
        rt = self.robots[robot]
        if rt.motion is not None and rt.motion.status == "running":
            raise RuntimeError(f"robot {robot} is still executing {rt.motion.label}")
        rec = MotionRecord(robot, label, traj.q[-1].copy(), self.t, straight=traj)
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

    def add_obstacle(self, obstacle: ScriptedObstacle) -> None:
        """A scripted body that moves through the cell on the executor's clock; the robots
        know of it only through the fixed depth camera."""
        self.sim.add_obstacle(obstacle.box)
        self.sim.set_body_pose(obstacle.box.name, obstacle.pose_at(self.t))
        self.obstacles.append(obstacle)

    def attach(self, robot: str, part: str, size: np.ndarray) -> None:
        """A grasp: in the simulated world and in every planning scene."""
        self.sim.attach(part, robot)
        T_tcp_part = np.linalg.inv(self.sim.link_pose(robot, "tcp")) @ self.sim.body_pose(part)
        for name, rt in self.robots.items():
            if name == robot:
                rt.fast.attach(part, size, T_tcp_part)
                rt.exact.attach(part, size, T_tcp_part)
            else:
                rt.fast.set_replica_attachment(robot, part, size, T_tcp_part)
                rt.exact.set_replica_attachment(robot, part, size, T_tcp_part)

    def detach(self, robot: str, part: str) -> None:
        self.sim.detach(part)
        for name, rt in self.robots.items():
            if name == robot:
                rt.fast.detach()
                rt.exact.detach()
            else:
                rt.fast.set_replica_attachment(robot, None)
                rt.exact.set_replica_attachment(robot, None)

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

    def _sync_replicas(self) -> None:
        js = self._joint_states()
        for rt in self.robots.values():
            rt.monitor.update_joint_states(js)

    def _note(self, robot: str, event: str, detail: str = "") -> None:
        self.log.append((self.t, robot, event, detail))

    def _plan(self, rt: _Runtime, replan: bool) -> None:
        rec = rt.motion
        assert rec is not None
        req = PlanRequest(rt.name, rt.controller.q.copy(), rec.q_goal, replan, rec.stage)
        self._sync_replicas()
        self._remember_others(rt)
        w0 = time.perf_counter()
        traj, reason = self.planner(req, rt.fast, rt.exact)
        wall = time.perf_counter() - w0
        rec.planning_wall_s += wall
        rt.busy_until = self.t + (wall if self.count_planning_time else 0.0)
        if traj is None:
            rt.plan_failures += 1
            self._note(rt.name, "plan_failed", reason)
            if rt.plan_failures >= self.give_up.max_plan_failures:
                self._fail(rt, f"no path after {rt.plan_failures} attempts: {reason}")
                return
            rt.pending_traj = None
            if reason.startswith("start_invalid") and self._retreat(rt):
                return
            rt.state = "waiting"
            rt.busy_until += self.give_up.retry_wait_s
            return
        rt.plan_failures = 0
        rec.planned_paths.append(traj.q.copy())
        self._note(rt.name, "replan" if replan else "plan", f"{traj.duration:.2f} s")
        rt.pending_traj, rt.state = traj, "planning"

    def _remember_others(self, rt: _Runtime) -> None:
        rt.plan_others = {
            n: o.controller.q.copy() for n, o in self.robots.items() if n != rt.name
        }

    def _fail(self, rt: _Runtime, reason: str) -> None:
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
        frame = self.sim.render_fixed_camera(self.camera.name, shadow=False)
        self.wmap.integrate(
            frame.depth,
            frame.intrinsics,
            frame.T_world_camera,
            self._joint_states(),
            self.sim.held_parts(),
        )
        centers = self.wmap.occupied_centers()
        for rt in self.robots.values():
            if rt.name not in self.map_blind:
                rt.monitor.update_map(self.wmap.field, centers, self.wmap.resolution)

    def step(self) -> None:
        for ob in self.obstacles:
            self.sim.set_body_pose(ob.box.name, ob.pose_at(self.t))
        self._camera_due()
        self._sync_replicas()
        for rt in self.robots.values():
            self._decide(rt)
        for name, rt in self.robots.items():
            if rt.controller.moving:
                rt.last_moving_t = self.t
            st = rt.controller.step()
            self.sim.set_joint_positions(name, st.q)
            rec = rt.motion
            if rec is not None and rec.status == "running":
                rec.q_path.append(st.q.copy())
                rec.t_path.append(self.t + self.dt)
        self.t += self.dt
        self._cycle += 1
        if self._cycle % self.contact_check_every == 0:
            self._judge()
        for hook in self.step_hooks:
            hook(self)

    def _judge(self) -> None:
        for c in self.sim.collisions():
            self.real_contacts.append((self.t, c.a, c.b, c.distance))
        names = list(self.robots)
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                self.min_separation = min(
                    self.min_separation, self.sim.min_distance_between_robots(a, b, 1.0)
                )

    def _decide(self, rt: _Runtime) -> None:
        rec = rt.motion
        if rec is None or rec.status != "running":
            return
        ctl = rt.controller
        if self.t - rec.t_start > self.give_up.timeout_s:
            self._fail(rt, f"timeout after {self.give_up.timeout_s:.0f} s")
            return
        if rt.state in ("planning", "waiting"):
            if self.t + 1e-12 < rt.busy_until:
                return
            if rt.state == "waiting":
                self._plan(rt, replan=True)
                return
            traj = rt.pending_traj
            assert traj is not None
            # the arm may have drifted while braking: start from where it is
            if np.max(np.abs(traj.q[0] - ctl.q)) > 1e-3:
                self._plan(rt, replan=True)
                return
            ctl.follow(traj)
            rt.pending_traj, rt.state = None, "executing"
            return
        if rt.state == "retreating":
            if not ctl.moving:
                self._plan(rt, replan=True)
            return
        if rt.state == "stopping":
            if not ctl.moving:
                rec.replans += 1
                if rec.replans - rec.yield_replans > self.give_up.max_replans:
                    self._fail(rt, f"gave up after {self.give_up.max_replans} replans")
                    return
                # still (nearly) touching something: back off first, a plan from here would
                # be stopped again at once
                if rt.monitor.check(ctl.q).kind == CONTACT and self._retreat(rt):
                    return
                self._plan(rt, replan=True)
            return
        decision = rt.monitor.check(ctl.q)
        last_d, rt.last_d = rt.last_d, decision.d_min
        rt.prev_d = last_d
        raw, raw_kind = decision, decision.kind
        if decision.kind == NEAR and not self._threatening(rt, decision, last_d):
            decision = Decision(CLEAR, decision.d_min, decision.d_self)
        if rt.state == "holding":
            # on again once nothing is within epsilon, or after a second without closing in
            held_s = self.t - rt.avoid_since
            clear = raw_kind == CLEAR or (decision.kind == CLEAR and held_s > self.hold_s)
            if clear and not ctl.moving:
                self._resume_straight(rt)
            elif self.t - rt.avoid_since > self.give_up.timeout_s / 2:
                self._fail(rt, f"held {self.t - rt.avoid_since:.0f} s for a near-collision")
            return
        if decision.kind == CONTACT:
            rec.contacts_predicted += 1
            self._publish(rt, decision)
            ctl.halt()
            # a given straight motion holds (see below) instead of replanning
            rt.state = "stopping" if rec.straight is None else "holding"
            rt.avoid_since = self.t
            self._note(rt.name, "stop", f"predicted contact d={decision.d_min:.3f}")
            return
        if rt.state == "executing":
            self._separation_speed(rt)
            if ctl.finished and not ctl.moving:
                rec.status, rec.t_end = "done", self.t
                rt.state = "idle"
                self._note(rt.name, "done", rec.label)
                return
            if decision.kind == NEAR:
                rec.near_collisions += 1
                self._publish(rt, decision)
                self._note(rt.name, "near_collision", f"d={decision.d_min:.3f}")
                if rec.straight is not None:
                    # a short given motion (a descent, a lift) inside the part's approach
                    # volume: replanning from there starts in contact with the part or its
                    # support; it holds still until the way is clear, then goes on
                    ctl.stop(self.give_up_brake)
                    rt.state, rt.avoid_since = "holding", self.t
                    self._note(rt.name, "hold", "until the near-collision clears")
                    return
                other = self._yield_to(rt, decision)
                if other is not None:
                    ctl.stop(self.give_up_brake)
                    rt.state, rt.avoid_since, rt.yield_to = "yielding", self.t, other
                    self._note(rt.name, "yield", f"waits for {other}")
                    return
                rt.state, rt.avoid_since = "avoiding", self.t
                self._avoid(rt, decision)
            return
        if rt.state == "yielding":
            # wait until the robot given way to is out of reach (nothing within epsilon), has
            # ended its motion, or has stood still for `yield_patience_s` (a robot that
            # stops only to replan is still on its way through)
            other = self.robots.get(rt.yield_to)
            blocker = rt.yield_to
            in_reach = raw_kind != CLEAR and any(
                p.kind == "robot" and p.b.split("/")[0] == blocker for p in raw.pairs
            )
            if (
                not in_reach
                or other is None
                or other.motion is None
                or other.motion.status != "running"
                or self.t - other.last_moving_t > self.yield_patience_s
            ):
                if not ctl.moving:
                    # a replan after waiting for another robot to pass counts as a replan
                    # but not towards giving up (the wait is bounded by `timeout_s`)
                    rec.replans += 1
                    rec.yield_replans += 1
                    self._plan(rt, replan=True)
            elif self.t - rt.avoid_since > self.give_up.timeout_s / 2:
                self._fail(rt, f"waited {self.t - rt.avoid_since:.0f} s for {blocker}")
            return
        if rt.state == "avoiding":
            if decision.kind != NEAR:
                ctl.stop()
                rt.state = "stopping"
                return
            if self.t - rt.avoid_since > self.give_up.max_avoid_s:
                self._fail(rt, f"avoidance did not clear within {self.give_up.max_avoid_s} s")
                return
            if self.t - rt.avoid_since > self.avoid_replan_s:
                # still near after a while (the other robot parked there): replan around it
                ctl.stop()
                rt.state = "stopping"
                self._note(rt.name, "avoid_timeout", f"replanning after {self.avoid_replan_s} s")
                return
            self._publish(rt, decision)
            self._avoid(rt, decision)

    def _separation_speed(self, rt: _Runtime) -> None:
        """Speed and separation monitoring: while another robot moves, and it (or anything
        the map holds, such as what that robot carries unknown to the others) is within
        `slow_m` of this one, this one's trajectory runs slower, down to `min_speed` at
        epsilon, so that
        two arms meet at the near-collision distance slowly enough to steer or stop (two arms
        closing at full speed cross epsilon in well under a tenth of a second)."""
        ctl = rt.controller
        if not any(o.controller.moving for n, o in self.robots.items() if n != rt.name):
            ctl.speed_target = 1.0
            return
        dist = rt.monitor.last_distances  # this cycle's check, at ctl.q
        d = min(float(dist.d_robot[0]), float(dist.d_map[0]))  # the robot, or what it carries
        eps = rt.monitor.epsilon
        f = (d - eps) / max(self.slow_m - eps, 1e-6)
        ctl.speed_target = float(np.clip(f, self.min_speed, 1.0))

    def _obstacle_closing(self, rt: _Runtime, decision) -> bool:
        """Whether the gap to a map obstacle shrinks faster than the arm's own motion explains."""
        if not any(p.b == "octomap" for p in decision.pairs) or not np.isfinite(rt.prev_d):
            return False
        closing = (rt.prev_d - decision.d_min) / self.dt
        robot = self.cell.robot(rt.name)
        J = robot.kinematics.jacobian(rt.controller.q)
        v = (J @ rt.controller.qd)[:3]
        c = decision.vectors.sum(axis=0)
        own = float(np.dot(v, c / np.linalg.norm(c))) if np.linalg.norm(c) > 1e-9 else 0.0
        return closing > max(own, 0.0) + 0.02

    def _threatening(self, rt: _Runtime, decision, last_d: float) -> bool:
        """A near-collision calls for avoidance only while the gap is closing, and only with
        something the plan did not know about: a robot that is moving or that has moved since
        this trajectory was made (one standing where it stood then was in the scene, as a
        replica, when the path was planned with its d_min), or the map."""
        if decision.d_min >= last_d - 1e-5:
            return False
        for p in decision.pairs:
            if p.b == "octomap":
                return True
            if p.kind == "robot":
                name = p.b.split("/")[0]
                other = self.robots.get(name)
                if other is None:
                    continue
                if other.controller.moving:
                    return True
                # standing now, but not where it stood when this trajectory was made
                then = rt.plan_others.get(name)
                if then is None or np.max(np.abs(then - other.controller.q)) > 1e-3:
                    return True
        return False

    def _yield_to(self, rt: _Runtime, decision) -> str | None:
        """Right of way between robots: when the near-collision is with another robot that is
        itself moving, the robot listed later in the cell yields (stops and waits until the
        other has passed or stopped), so that two arms never steer around each other at once
        (which only repeats the near-collision on both sides)."""
        order = [r.name for r in self.cell.robots]
        for p in decision.pairs:
            if p.kind != "robot":
                continue
            other = p.b.split("/")[0]
            ort = self.robots.get(other)
            if ort is None or not ort.controller.moving:
                continue
            if order.index(rt.name) > order.index(other):
                return other
        return None

    def _resume_straight(self, rt: _Runtime) -> None:
        """Go on with a held straight motion from where the arm stands: the rest of the
        given trajectory from its sample nearest to the current configuration, retimed at
        the original pace."""
        rec = rt.motion
        assert rec is not None and rec.straight is not None
        traj, q = rec.straight, rt.controller.q
        i = int(np.argmin(np.max(np.abs(traj.q - q), axis=1)))
        rest_q = np.vstack([q, traj.q[i + 1 :]]) if i + 1 < len(traj.q) else np.vstack([q, q])
        rest_t = np.concatenate([[0.0], traj.t[i + 1 :] - traj.t[i]])
        if len(rest_t) < 2 or np.any(np.diff(rest_t) <= 0):
            rest_t = np.array([0.0, 0.2])
        rest = JointTrajectory.from_positions(rest_t, rest_q)
        rec.replans += 1
        rt.controller.follow(rest)
        rt.state = "executing"
        self._note(rt.name, "resume", f"{rest.duration:.2f} s left")

    def _retreat(self, rt: _Runtime) -> bool:
        """Back off along the path the arm came by (known to have been clear when it was
        driven) over the last `retreat_s` seconds, at a moderate speed; used when the arm is
        too close to something to plan from where it stands (an obstacle ran into it)."""
        rec = rt.motion
        if rec is None or len(rec.q_path) < 2:
            return False
        n = max(2, int(self.retreat_s / self.dt))
        back = np.array(rec.q_path[-n:][::-1])
        keep = [0]
        for i in range(1, len(back)):  # drop standstill samples
            if np.max(np.abs(back[i] - back[keep[-1]])) > 1e-4:
                keep.append(i)
        back = back[keep]
        if len(back) < 2 or np.max(np.abs(back[0] - rt.controller.q)) > 1e-3:
            return False
        step = np.max(np.abs(np.diff(back, axis=0)) / rt.controller.v_max, axis=1)
        t = np.concatenate([[0.0], np.cumsum(np.maximum(step / 0.3, 1e-3))])  # 30 % speed
        rt.controller.follow(JointTrajectory.from_positions(t, back))
        rt.state = "retreating"
        self._note(rt.name, "retreat", f"{t[-1]:.2f} s back along its path")
        return True

    def _avoid(self, rt: _Runtime, decision) -> None:
        robot = self.cell.robot(rt.name)
        T, J = robot.kinematics.fk_and_jacobian(rt.controller.q)
        m = float(np.linalg.cond(J @ J.T))
        if m > self.give_up.singular_condition:
            self._fail(
                rt, f"deadlock: avoidance reached a near-singular configuration (cond {m:.0f})"
            )
            return
        v = (J @ rt.controller.qd)[:3]
        s = steer(v, decision.vectors, retreat_speed=0.2)
        v_out = s.v_out
        if self._obstacle_closing(rt, decision):
            # the obstacle itself comes at the arm (it is not the arm's own motion that closes
            # the gap): turning v cannot help, the tool gets out of its way along -c
            c = decision.vectors.sum(axis=0)
            if np.linalg.norm(c) > 1e-9:
                v_out = -self.flee_speed * c / np.linalg.norm(c)
        twist = np.concatenate([v_out, np.zeros(3)])
        qd = dls_joint_velocity(J, twist, damping=0.05, v_max=robot.params.velocity_limits)
        # look ahead: where this velocity takes the arm in `lookahead_s` must stay clear of
        # everything (the steering only knows the near pairs); otherwise slow down, then stop
        # (the arm keeps part of its current velocity while it turns: both are looked at)
        ctl = rt.controller
        coast = ctl.q + ctl.qd * self.lookahead_s
        for scale in (1.0, 0.5, 0.25, 0.0):
            q_next = ctl.q + scale * qd * self.lookahead_s
            Q = np.stack([q_next, 0.5 * (q_next + coast)])
            if scale == 0.0 or float(rt.fast.distances_batch(Q).d_total.min()) > 0.02:
                break
        if scale == 0.0:
            ctl.stop(self.give_up_brake)
            return
        ctl.command_velocity(scale * qd)

    def _publish(self, rt: _Runtime, decision) -> None:
        pairs = tuple(
            (p.a, p.b, float(p.distance), tuple(p.point_a.tolist()), tuple(p.point_b.tolist()))
            for p in decision.pairs
        )
        self.events.append(MonitorEvent(self.t, rt.name, decision.kind, decision.d_min, pairs))

    @property
    def modes(self) -> dict[str, Mode]:
        return {n: rt.controller.mode for n, rt in self.robots.items()}
