"""The expert's trajectory primitives: the minimum-jerk profile, Flash & Hogan's minimum-jerk
path through a via-point, and the half-turn symmetry of a top-down grasp.
"""

from __future__ import annotations

import numpy as np


def min_jerk(s: np.ndarray) -> np.ndarray:
    """The minimum-jerk profile 10 s^3 - 15 s^4 + 6 s^5 on [0, 1]."""
    s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def min_jerk_via(
    p0: np.ndarray, via: np.ndarray, p1: np.ndarray, tau_via: float, tau: np.ndarray
) -> np.ndarray:
    """Flash & Hogan's minimum-jerk path from rest at p0 through `via` at phase `tau_via` to
    rest at p1, at phases tau in [0, 1]: (M, 3)."""
    p0, via, p1 = (np.asarray(v, dtype=float) for v in (p0, via, p1))
    t1 = float(tau_via)
    if not 0.0 < t1 < 1.0:
        raise ValueError(f"tau_via must lie in (0, 1), got {tau_via!r}")
    u = 1.0 - t1
    # unknowns a3, a4, a5, c (a0 = p0, a1 = a2 = 0); rows: x(1), x'(1), x''(1), x(t1)
    M = np.array(
        [
            [1.0, 1.0, 1.0, u**5],
            [3.0, 4.0, 5.0, 5.0 * u**4],
            [6.0, 12.0, 20.0, 20.0 * u**3],
            [t1**3, t1**4, t1**5, 0.0],
        ]
    )
    rhs = np.stack([p1 - p0, np.zeros(3), np.zeros(3), via - p0])
    coef = np.linalg.solve(M, rhs)  # (4, 3)
    tau = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    basis = np.stack([tau**3, tau**4, tau**5, np.maximum(tau - t1, 0.0) ** 5], axis=-1)
    return p0 + basis @ coef


def _path_length(p: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def _rot_angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def _half_turn_z(T: np.ndarray) -> np.ndarray:
    out = T.copy()
    out[:3, 0] = -T[:3, 0]
    out[:3, 1] = -T[:3, 1]
    return out


def _nearer_grasp(T: np.ndarray, R_ref: np.ndarray) -> np.ndarray:
    """T or T turned half a turn about its z axis, whichever is nearer R_ref."""
    F = _half_turn_z(T)
    return F if _rot_angle(R_ref, F[:3, :3]) < _rot_angle(R_ref, T[:3, :3]) else T
