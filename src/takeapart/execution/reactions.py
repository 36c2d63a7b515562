"""The executor's reactions to what the monitor reports: each arm's decision every cycle
(`_decide`: contact -> stop, near-collision -> hold, yield or avoid, then replan; the give-up
rule), speed and separation monitoring,
whether a near-collision threatens, right of way between robots, resuming a held straight
motion, retreating along the path come by, avoid_collision (the paper's eqs. 8-9 mapped to
joint velocities by damped least squares, with a look-ahead) and publishing monitor events.

A mixin of `ReactiveExecutor` (it reads the executor's arms, clock and parameters).
"""

from __future__ import annotations

import numpy as np

from takeapart.execution.avoidance import dls_joint_velocity, scale_to_limits, steer
from takeapart.execution.coordination import first_conflict, trajectory_samples
from takeapart.execution.monitor import CLEAR, CONTACT, NEAR, Decision, MonitorEvent
from takeapart.execution.records import ArmState
from takeapart.execution.singularity import escape_path, keep_conditioned, sv_damping
from takeapart.execution.start_state import free_start_nearby
from takeapart.execution.trajectory import JointTrajectory
from takeapart.planning.validity import DEFAULT_D_MIN
from takeapart.robots.singularity import SingularityMeasure


class Reactions:
    def _decide(self, rt: ArmState) -> None:
        rec = rt.motion
        if rec is None or rec.status != "running":
            return
        ctl = rt.controller
        if self.t - rec.t_start > self.give_up.timeout_s:
            self._fail(rt, f"timeout after {self.give_up.timeout_s:.0f} s")
            return
        if rt.state in ("backing_off", "giving_way"):  # a deadlock's rule (`deadlock`)
            self.deadlock.step_yielder(self, rt)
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
            if not rec.escape and self._way_taken(rt, traj):
                return
            ctl.follow(traj)
            rt.pending_traj, rt.state = None, "executing"
            return
        if rt.state in ("retreating", "escaping"):
            if not ctl.moving:
                self._plan(rt, replan=True)
            return
        if rt.state == "stopping":
            if not ctl.moving:
                rec.replans += 1
                if rt.held_stop and self._refit_held(rt.name):
                    # the held part had shifted in the tool: corrected, replanned with it
                    rt.held_stop = False
                    rt.state, rt.busy_until = "waiting", self.t + self.give_up.retry_wait_s
                    return
                if rec.replans - rec.yield_replans > self.give_up.max_replans:
                    # past the quick replans: something stays in the way (an obstacle parked
                    # on the route); wait for it to clear, replanning at a bounded rate, for
                    # the user's time
                    waited = self.t - rec.t_start
                    if waited > self.give_up.blocked_for_s:
                        self._fail(rt, f"gave up after {waited:.0f} s blocked "
                                       f"({rec.replans} replans)")  # fmt: skip
                        return
                    rt.state, rt.busy_until = "waiting", self.t + self.give_up.retry_wait_s
                    self._note(rt.name, "wait", f"the way is blocked; replans every "
                                                f"{self.give_up.retry_wait_s:.0f} s")  # fmt: skip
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
        if decision.kind == CONTACT and not (rec.escape and decision.d_min >= last_d - 1e-4):
            rec.contacts_predicted += 1
            # the held part against voxels right on it (within half a voxel diagonal: the
            # surface of a part that stuck out of its box), not something a few cm away
            touch = self.wmap.map.resolution * np.sqrt(3.0) / 2.0
            rt.held_stop = any("/held:" in p.a and p.b == "octomap" and p.distance <= touch
                               for p in decision.pairs)  # fmt: skip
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
            if rec.straight is None and self._route_blocked(rt):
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

    def _way_taken(self, rt: ArmState, traj: JointTrajectory) -> bool:
        """Start coordination (`execution.coordination`): whether this arm must not start
        `traj` yet because it would come near another arm's way. It then waits, checking again
        every `start_recheck_s`; a planned motion is planned again once the arm in the way
        stands (the plan knew it where it stood before) or after `start_wait_s`; a given
        straight motion starts after `start_wait_s` all the same (the monitor holds it)."""
        if not self.coordinate_starts:
            return False
        dt = self.start_sample_s
        others = {}
        for name, o in self.robots.items():
            if name == rt.name:
                continue
            Q = o.controller.ahead(dt)
            then = rt.plan_others.get(name)
            if len(Q) == 1 and then is not None and np.max(np.abs(then - Q[0])) <= 1e-3:
                continue  # it stands where the plan saw it
            others[name] = Q
        c = None
        if others:
            own = trajectory_samples(traj.t, traj.q, dt)
            c = first_conflict(rt.fast, own, others, dt, self.start_slack_s, rt.monitor.epsilon)
        if c is None:
            rt.way_wait_since = None
            return False
        if rt.way_wait_since is None:
            rt.way_wait_since = self.t
            self._note(rt.name, "way_wait", f"waits for {c.robot}: {c.d_m:.2f} m from its "
                                            f"way {c.t_s:.1f} s into the motion")  # fmt: skip
        waited = self.t - rt.way_wait_since
        straight = rt.motion is not None and rt.motion.straight is not None
        if straight and waited >= self.start_wait_s:
            rt.way_wait_since = None
            return False
        if not straight and (not c.moving or waited >= self.start_wait_s):
            rt.way_wait_since = None
            self._note(rt.name, "way_replan", f"{c.robot} {'moves' if c.moving else 'stands'}"
                                              f" in the way after {waited:.1f} s")  # fmt: skip
            self._plan(rt, replan=True)
            return True
        rt.busy_until = self.t + self.start_recheck_s
        return True

    def _separation_speed(self, rt: ArmState) -> None:
        """Speed and separation monitoring: while another robot moves, and it (or what it
        carries) is within `slow_m` of this one and the gap between them shrinks (faster than
        `ssm_closing_mps`), this one's trajectory runs slower, down to `min_speed` at epsilon,
        so that
        two arms meet at the near-collision distance slowly enough to steer or stop (two arms
        closing at full speed cross epsilon in well under a tenth of a second)."""
        ctl = rt.controller
        if not any(o.controller.moving for n, o in self.robots.items() if n != rt.name):
            ctl.speed_target = 1.0
            return
        dist = rt.monitor.last_distances  # this cycle's check, at ctl.q
        # the other robots' bodies and what they carry (their replicas' attachments); not the
        # map: a descent into the tray, which the map holds, would otherwise crawl whenever
        # any robot anywhere moves (what a robot carries unknown to the others, case study
        # II's disturbance, rides on that robot, whose body slows this one as it comes near)
        d = float(dist.d_robot[0])
        prev = self._ssm_last_d.get(rt.name, d)
        self._ssm_last_d[rt.name] = d
        eps = rt.monitor.epsilon
        if d > eps and (prev - d) / self.dt <= self.ssm_closing_mps:
            # the gap does not shrink (the other moves away, or alongside): no need to slow;
            # ISO/TS 15066's protective separation distance likewise grows with the speed at
            # which the two close in, and is nothing for two that part
            ctl.speed_target = 1.0
            return
        f = (d - eps) / max(self.slow_m - eps, 1e-6)
        ctl.speed_target = float(np.clip(f, self.min_speed, 1.0))

    def _obstacle_closing(self, rt: ArmState, decision) -> bool:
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

    def _route_blocked(self, rt: ArmState) -> bool:
        """Look along the route: once per map update, the next `route_horizon_s` of the
        planned trajectory against the voxels its plan did not know (`monitor.route_contact`).
        Where it meets them, the arm brakes now and plans again (then waits for the way to
        clear, as after any stop): something parked on the route is stopped for while the arm
        can still stop, not 1 cm before it. A given straight motion (a descent, a lift) is
        short and slow and keeps the check at its own configuration."""
        if not rt.monitor.route_check_due():
            return False
        Q = rt.controller.ahead(self.route_dt_s, within_s=self.route_horizon_s)
        k = rt.monitor.route_contact(Q)
        if k is None:
            return False
        rt.motion.contacts_predicted += 1
        rt.controller.stop(self.give_up_brake)
        rt.state, rt.avoid_since = "stopping", self.t
        self._note(rt.name, "stop", f"the route meets what its plan did not know "
                                    f"{k * self.route_dt_s:.2f} s ahead")  # fmt: skip
        return True

    def _threatening(self, rt: ArmState, decision, last_d: float) -> bool:
        """A near-collision calls for avoidance only while the gap is closing, and only with
        something the plan did not know about: a robot that is moving or that has moved since
        this trajectory was made (one standing where it stood then was in the scene, as a
        replica, when the path was planned with its d_min), or voxels of the map that the plan
        did not know."""
        if decision.d_min >= last_d - 1e-5:
            return False
        for p in decision.pairs:
            if p.b == "octomap":
                if decision.map_new:  # voxels the plan knew are no threat (`monitor`)
                    return True
                continue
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

    def _yield_to(self, rt: ArmState, decision) -> str | None:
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

    def _resume_straight(self, rt: ArmState) -> None:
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

    def _retreat(self, rt: ArmState) -> bool:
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

    def _free_start(self, rt: ArmState) -> bool:
        """No plan starts where the arm stands (inside d_min, not in contact) and there is no
        path come by to back along: a short slow joint move to the nearest valid state nearby
        (`start_state.free_start_nearby`, MoveIt's FixStartStateCollision), then a plan from
        there. At most `max_escapes` per motion, shared with the singular escapes."""
        rec = rt.motion
        if rec is None or rec.escapes >= self.give_up.max_escapes:
            return False
        ctl, p = rt.controller, self.cell.robot(rt.name).params
        rng = np.random.default_rng([rec.escapes, int(round(self.t / self.dt))])
        d_total = lambda Q: rt.fast.distances_batch(np.atleast_2d(Q)).d_total  # noqa: E731
        q_new = free_start_nearby(ctl.q, d_total, DEFAULT_D_MIN, p.lower, p.upper, rng)
        if q_new is None:
            return False
        rec.escapes += 1
        # smoothstep from rest to rest, its peak joint speed (1.5x the mean) at 30 % of the limit
        T = max(1.5 * float(np.max(np.abs(q_new - ctl.q) / ctl.v_max)) / 0.3, 0.2)
        tau = np.linspace(0.0, 1.0, 21)
        Q = ctl.q + (3 * tau**2 - 2 * tau**3)[:, None] * (q_new - ctl.q)
        ctl.follow(JointTrajectory.from_positions(tau * T, Q))
        rt.state = "retreating"
        self._note(rt.name, "free_start", f"{np.max(np.abs(q_new - ctl.q)):.3f} rad to a "
                                          f"start the planner accepts")  # fmt: skip
        return True

    def _avoid(self, rt: ArmState, decision) -> None:
        """avoid_collision: the paper's steering (eqs. 8-9) mapped to the joints by damped
        least squares; ours (`execution.singularity`): the damping grows near a singularity,
        a barrier keeps the condition number under half the singular limit, and an arm that
        reaches the limit all the same escapes in joint space instead of failing."""
        robot = self.cell.robot(rt.name)
        T, J = robot.kinematics.fk_and_jacobian(rt.controller.q)
        m = float(np.linalg.cond(J @ J.T))
        if m > self.give_up.singular_condition:
            self._escape_singularity(rt, m)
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
        qd = dls_joint_velocity(J, twist, damping=sv_damping(J), v_max=None)
        qd, _ = keep_conditioned(
            self._measure(rt.name), rt.controller.q, qd, 0.5 * self.give_up.singular_condition
        )
        qd = scale_to_limits(qd, robot.params.velocity_limits)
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

    def _measure(self, robot: str) -> SingularityMeasure:
        cache = self.__dict__.setdefault("_measures", {})
        if robot not in cache:
            cache[robot] = SingularityMeasure.of(self.cell.robot(robot))
        return cache[robot]

    def _escape_singularity(self, rt: ArmState, cond: float) -> None:
        """The avoidance has driven the arm past the singular limit: leave in joint space
        down the gradient of the condition number (a short path, checked against the fast
        scene, `singularity.escape_path`), then replan (`singular_escape`). At most
        `max_escapes` per motion; give-up stays the last resort, with its reason."""
        rec = rt.motion
        assert rec is not None
        ctl = rt.controller
        target = 0.1 * self.give_up.singular_condition
        path = None
        if rec.escapes < self.give_up.max_escapes:
            path = escape_path(
                self._measure(rt.name), ctl.q,
                lambda Q: rt.fast.distances_batch(Q).d_total, target, ctl.v_max,
            )  # fmt: skip
        if path is None:
            self._fail(rt, f"deadlock: avoidance reached a near-singular configuration "
                           f"(cond {cond:.0f}) and found no escape "
                           f"({rec.escapes} escapes before)")  # fmt: skip
            return
        rec.escapes += 1
        ctl.follow(path)
        rt.state = "escaping"
        c_end = float(self._measure(rt.name).condition_numbers(path.q[-1])[0])
        self._note(rt.name, "singular_escape", f"cond {cond:.0f} -> {c_end:.0f} in "
                                                f"{path.duration:.2f} s")  # fmt: skip

    def _publish(self, rt: ArmState, decision) -> None:
        pairs = tuple(
            (p.a, p.b, float(p.distance), tuple(p.point_a.tolist()), tuple(p.point_b.tolist()))
            for p in decision.pairs
        )
        self.events.append(MonitorEvent(self.t, rt.name, decision.kind, decision.d_min, pairs))
