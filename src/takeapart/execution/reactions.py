"""The executor's reactions to what the monitor reports: speed and separation monitoring,
whether a near-collision threatens, right of way between robots, resuming a held straight
motion, retreating along the path come by, avoid_collision (the paper's eqs. 8-9 mapped to
joint velocities by damped least squares, with a look-ahead) and publishing monitor events.

A mixin of `ReactiveExecutor` (it reads the executor's arms, clock and parameters).
"""

from __future__ import annotations

import numpy as np

from takeapart.execution.avoidance import dls_joint_velocity, steer
from takeapart.execution.monitor import MonitorEvent
from takeapart.execution.records import ArmState
from takeapart.execution.trajectory import JointTrajectory


class Reactions:
    def _separation_speed(self, rt: ArmState) -> None:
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

    def _threatening(self, rt: ArmState, decision, last_d: float) -> bool:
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

    def _avoid(self, rt: ArmState, decision) -> None:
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

    def _publish(self, rt: ArmState, decision) -> None:
        pairs = tuple(
            (p.a, p.b, float(p.distance), tuple(p.point_a.tolist()), tuple(p.point_b.tolist()))
            for p in decision.pairs
        )
        self.events.append(MonitorEvent(self.t, rt.name, decision.kind, decision.d_min, pairs))
