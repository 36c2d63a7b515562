"""A time-parameterised joint trajectory sampled at the controller rate."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class JointTrajectory:
    """Samples t (T,) strictly increasing from 0, positions q (T, 6), velocities qd (T, 6)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1 or len(t) < 1 or np.any(np.diff(t) <= 0):
            raise ValueError("trajectory times must be a strictly increasing 1-D array")
        if self.q.shape != (len(t), 6) or self.qd.shape != (len(t), 6):
            raise ValueError("q and qd must have shape (len(t), 6)")

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @classmethod
    def from_positions(cls, t: np.ndarray, q: np.ndarray) -> JointTrajectory:
        """Velocities by central differences (one-sided at the ends, zero at rest ends)."""
        t = np.asarray(t, dtype=float)
        q = np.asarray(q, dtype=float)
        qd = np.gradient(q, t, axis=0) if len(t) > 1 else np.zeros_like(q)
        qd[0] = 0.0
        qd[-1] = 0.0
        return cls(t - t[0], q, qd)

    def sample(self, tau: float) -> tuple[np.ndarray, np.ndarray]:
        """(q, qd) at time tau from the start (linear between samples, clamped at the ends)."""
        t = self.t
        if tau <= t[0]:
            return self.q[0].copy(), self.qd[0].copy()
        if tau >= t[-1]:
            return self.q[-1].copy(), np.zeros(6)
        i = int(np.searchsorted(t, tau) - 1)
        w = (tau - t[i]) / (t[i + 1] - t[i])
        return (1 - w) * self.q[i] + w * self.q[i + 1], (1 - w) * self.qd[i] + w * self.qd[i + 1]
