"""The robot controller in simulated time: follows a time-parameterised joint trajectory at a
fixed rate, tracks a commanded joint velocity (for avoidance), and stops in a controlled way.

The simulated drives track the reference exactly (a kinematic model, as a position-controlled
UR arm under servoj); what matters for the paper's loop is when motion starts, is interrupted
and stops. A stop decelerates every joint along the current direction of motion in joint space
(all joints reach zero together), within the acceleration limit (`stop`) or the protective-stop
limit (`halt`, `halt_factor` times higher, as a UR protective stop brakes harder than a
planned motion), so the robot stays on the path it was following while it brakes.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from takeapart.execution.trajectory import JointTrajectory


class Mode(StrEnum):
    IDLE = "idle"
    TRACKING = "tracking"
    VELOCITY = "velocity"
    STOPPING = "stopping"


@dataclass
class ControllerState:
    q: np.ndarray
    qd: np.ndarray
    mode: Mode


class JointController:
    def __init__(
        self,
        q0: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        v_max: np.ndarray,
        a_max: np.ndarray,
        rate_hz: float = 125.0,
        halt_factor: float = 4.0,
    ):
        self.q = np.asarray(q0, dtype=float).copy()
        self.qd = np.zeros(6)
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.v_max, self.a_max = np.asarray(v_max, float), np.asarray(a_max, float)
        self.dt = 1.0 / rate_hz
        self.halt_factor = halt_factor
        self.mode = Mode.IDLE
        self._traj: JointTrajectory | None = None
        self._tau = 0.0
        self._qd_cmd = np.zeros(6)
        self._decel = np.zeros(6)
        self.finished = False  # the last trajectory ran to its end
        # speed override of trajectory tracking (the teach pendant's speed slider): the
        # trajectory's time runs at `speed` times real time; it follows `speed_target` at
        # most `speed_rate` per second, so that the joint accelerations stay bounded
        self.speed = 1.0
        self.speed_target = 1.0
        self.speed_rate = 1.5

    # -- commands -----------------------------------------------------------------------------
    def follow(self, traj: JointTrajectory) -> None:
        """Start `traj` from its beginning (its first sample must be the current q)."""
        if np.max(np.abs(traj.q[0] - self.q)) > 1e-3:
            raise ValueError("trajectory does not start at the robot's current configuration")
        self._traj, self._tau, self.mode, self.finished = traj, 0.0, Mode.TRACKING, False

    def command_velocity(self, qd: np.ndarray) -> None:
        """Track joint velocity `qd` (clamped to the speed limits) within the acceleration
        limits; used by avoid_collision."""
        scale = max(1.0, float(np.max(np.abs(qd) / self.v_max)))
        self._qd_cmd = np.asarray(qd, float) / scale
        self.mode = Mode.VELOCITY
        self._traj = None

    def stop(self, factor: float = 1.0) -> float:
        """Controlled stop: returns the time it will take."""
        a = self.a_max * factor
        t_stop = float(np.max(np.abs(self.qd) / a)) if np.any(self.qd) else 0.0
        self._decel = self.qd / t_stop if t_stop > 0 else np.zeros(6)
        self.mode = Mode.STOPPING if t_stop > 0 else Mode.IDLE
        self._traj = None
        return t_stop

    def halt(self) -> float:
        """Protective stop (contact): brake at `halt_factor` times the acceleration limit."""
        return self.stop(self.halt_factor)

    def ahead(self, dt_s: float, horizon_s: float = 0.5, within_s: float | None = None):
        """Where the arm will be, sampled every `dt_s` from now (row 0 = q), as far as its
        current command says: the rest of the trajectory it tracks (at the pace of its
        trajectory's own time, as at full speed; only its next `within_s` where given), the
        stop it brakes along, or `horizon_s` of the joint velocity it tracks; q alone when it
        stands."""
        if self.mode == Mode.TRACKING and self._traj is not None:
            left = self._traj.duration - self._tau
            if within_s is not None and within_s < left:
                n = int(np.floor(within_s / dt_s + 1e-9))
                rows = [self._traj.sample(self._tau + k * dt_s)[0] for k in range(1, n + 1)]
                return np.vstack([self.q, *rows])
            n = int(np.ceil(left / dt_s - 1e-9))
            rows = [self._traj.sample(self._tau + k * dt_s)[0] for k in range(1, n)]
            return np.vstack([self.q, *rows, self._traj.q[-1]])
        if self.mode == Mode.STOPPING:
            t_stop = float(np.max(np.abs(self.qd) / np.maximum(np.abs(self._decel), 1e-12)))
            t = np.append(np.arange(0.0, t_stop, dt_s), t_stop)
            return self.q + np.outer(t - 0.5 * t**2 / max(t_stop, 1e-12), self.qd)
        if self.mode == Mode.VELOCITY:
            t = np.arange(0.0, horizon_s + 1e-9, dt_s)
            return self.q + np.outer(t, self.qd)
        return self.q[None].copy()

    @property
    def moving(self) -> bool:
        return self.mode != Mode.IDLE

    # -- one control cycle --------------------------------------------------------------------
    def step(self) -> ControllerState:
        dt = self.dt
        if self.mode == Mode.TRACKING and self._traj is not None:
            ds = self.speed_rate * dt
            self.speed += float(np.clip(self.speed_target - self.speed, -ds, ds))
            self._tau += dt * self.speed
            q, qd = self._traj.sample(self._tau)
            self.q, self.qd = q, qd * self.speed
            if self._tau >= self._traj.duration:
                self.qd = np.zeros(6)
                self.mode, self.finished, self._traj = Mode.IDLE, True, None
        elif self.mode == Mode.VELOCITY:
            dv = np.clip(self._qd_cmd - self.qd, -self.a_max * dt, self.a_max * dt)
            self.qd = self.qd + dv
            self.q = self.q + self.qd * dt
        elif self.mode == Mode.STOPPING:
            new = self.qd - self._decel * dt
            done = np.any(np.sign(new) != np.sign(self.qd)) | np.all(np.abs(new) < 1e-9)
            if done:
                # the last partial step: integrate to zero velocity
                frac = float(np.min(np.abs(self.qd) / np.maximum(np.abs(self._decel) * dt, 1e-12)))
                frac = min(frac, 1.0)
                self.q = self.q + 0.5 * self.qd * dt * frac
                self.qd = np.zeros(6)
                self.mode = Mode.IDLE
            else:
                self.q = self.q + 0.5 * (self.qd + new) * dt
                self.qd = new
        # the drives never leave their range
        clipped = np.clip(self.q, self.lower, self.upper)
        if np.any(clipped != self.q):
            self.qd = np.where(clipped != self.q, 0.0, self.qd)
            self.q = clipped
        return ControllerState(self.q.copy(), self.qd.copy(), self.mode)
