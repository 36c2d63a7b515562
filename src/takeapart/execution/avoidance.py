"""avoid_collision(): the paper's velocity steering (eqs. 8-9), written by hand (no library has
it), and the damped-least-squares map from the steered tool velocity to joint velocities.

Given the near-collision vectors c_n (each from the robot's point of a near pair towards the
obstacle's point), c = sum_n c_n. The tool velocity v is turned about k = (c x v)/|c x v| by

    phi = pi/2 - theta,   theta = arccos(c . v / (|c| |v|))                   (eq. 9)

with Rodrigues' formula (eq. 8)

    v_rot = v + sin(phi) (k x v) + (1 - cos(phi)) k x (k x v).

A rotation about c x v by a positive angle turns v away from c, so a head-on approach
(theta = 0) is turned by the largest angle (pi/2, v_rot perpendicular to c) and a tangential
pass (theta = pi/2) not at all. Two cases the paper's formula leaves open, decided here:

- theta > pi/2 (already moving away): phi would be negative and turn v back towards the
  obstacle; we apply no correction (phi = 0).
- v parallel to c (k undefined) or v ~ 0 (the robot is waiting and something approaches it):
  for a head-on v any axis perpendicular to c works; we take the one closest to the world's
  vertical plane through c so the tool is steered upwards or sideways consistently. For v ~ 0
  the robot retreats along -c at `retreat_speed`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Steering:
    v_in: np.ndarray
    v_out: np.ndarray
    c: np.ndarray
    theta: float  # angle between c and v (rad), nan when v ~ 0
    phi: float  # applied steering angle (rad)
    mode: str  # "rotate", "none" (moving away), "retreat" (v ~ 0)


def rodrigues(v: np.ndarray, k: np.ndarray, phi: float) -> np.ndarray:
    """Eq. 8: v rotated about the unit axis k by phi."""
    v = np.asarray(v, dtype=float)
    k = np.asarray(k, dtype=float)
    kv = np.cross(k, v)
    return v + np.sin(phi) * kv + (1.0 - np.cos(phi)) * np.cross(k, kv)


def steering_angle(c: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    """Eq. 9: (theta, phi) with phi = pi/2 - theta. theta is computed as
    atan2(|c x v|, c . v), equal to eq. 9's arccos but exact near 0 and pi."""
    theta = float(np.arctan2(np.linalg.norm(np.cross(c, v)), np.dot(c, v)))
    return theta, np.pi / 2 - theta


def _perpendicular_axis(c: np.ndarray) -> np.ndarray:
    up = np.array([0.0, 0.0, 1.0])
    k = np.cross(c, up)
    if np.linalg.norm(k) < 1e-9:  # c vertical: steer sideways
        k = np.cross(c, np.array([1.0, 0.0, 0.0]))
    return k / np.linalg.norm(k)


def steer(
    v: np.ndarray,
    near_vectors: np.ndarray,
    retreat_speed: float = 0.1,
    v_eps: float = 1e-4,
) -> Steering:
    """avoid_collision's velocity: v steered away from c = sum of `near_vectors` (N, 3)."""
    v = np.asarray(v, dtype=float)
    c = np.asarray(near_vectors, dtype=float).reshape(-1, 3).sum(axis=0)
    if np.linalg.norm(c) < 1e-12:
        return Steering(v, v.copy(), c, float("nan"), 0.0, "none")
    speed = float(np.linalg.norm(v))
    if speed < v_eps:
        return Steering(v, -retreat_speed * c / np.linalg.norm(c), c, float("nan"), 0.0, "retreat")
    theta, phi = steering_angle(c, v)
    if phi <= 0.0:
        return Steering(v, v.copy(), c, theta, 0.0, "none")
    k = np.cross(c, v)
    n = np.linalg.norm(k)
    k = _perpendicular_axis(c) if n < 1e-9 * np.linalg.norm(c) * speed else k / n
    return Steering(v, rodrigues(v, k, phi), c, theta, phi, "rotate")


def dls_joint_velocity(
    J: np.ndarray,
    twist: np.ndarray,
    damping: float = 0.05,
    v_max: np.ndarray | None = None,
) -> np.ndarray:
    """Joint velocities for a TCP twist (v, omega) by damped least squares,
    qd = J^T (J J^T + lambda^2 I)^-1 twist, scaled down uniformly to the joint speed limits.
    The damping keeps qd bounded near singular configurations (where the paper's robot got
    stuck), at the price of tracking error there."""
    J = np.asarray(J, dtype=float)
    m = J.shape[0]
    qd = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(m), np.asarray(twist, dtype=float))
    return qd if v_max is None else scale_to_limits(qd, v_max)


def scale_to_limits(qd: np.ndarray, v_max: np.ndarray) -> np.ndarray:
    """qd scaled down uniformly so that no joint exceeds its speed limit."""
    scale = float(np.max(np.abs(qd) / np.asarray(v_max)))
    return qd / scale if scale > 1.0 else qd
