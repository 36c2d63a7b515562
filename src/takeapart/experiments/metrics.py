"""The paper's comparison metrics on executed trajectories ("Comparison Metrics").

- path length: the cumulative Euclidean distance of the TCP positions (`tcp_path_length`,
  the one definition, `takeapart.robots.tcp`);
- deviation from a reference trajectory over normalised time (case study I, Fig. 7):
  both trajectories resampled at the same fractions s in [0, 1] of their own durations and
  the TCP distance taken at each (`deviation_profile`);
- manipulability: Yoshikawa's w = sqrt(det J J^T) and the condition number
  w_lambda = lambda_max / lambda_min of J J^T along a trajectory (case study II),
  resampled over normalised time (`condition_profile`);
- swept volume and overlap: `experiments.swept`.
"""

from __future__ import annotations

import numpy as np

from takeapart.robots.tcp import tcp_path_length, tcp_positions

__all__ = [
    "PROFILE_POINTS",
    "band",
    "condition_numbers",
    "condition_profile",
    "deviation_profile",
    "resample",
    "tcp_path_length",
    "tcp_positions",
]

PROFILE_POINTS = 101


def resample(t: np.ndarray, X: np.ndarray, n: int = PROFILE_POINTS) -> np.ndarray:
    """X (N, d) sampled at times t (N,), at n fractions of its duration (linear)."""
    t = np.asarray(t, float)
    X = np.asarray(X, float).reshape(len(t), -1)
    if len(t) == 0:
        raise ValueError("resample: empty trajectory")
    if len(t) == 1 or t[-1] <= t[0]:
        return np.repeat(X[:1], n, axis=0)
    s = (t - t[0]) / (t[-1] - t[0])
    grid = np.linspace(0.0, 1.0, n)
    return np.stack([np.interp(grid, s, X[:, j]) for j in range(X.shape[1])], axis=1)


def deviation_profile(
    t_exec: np.ndarray,
    P_exec: np.ndarray,
    t_ref: np.ndarray,
    P_ref: np.ndarray,
    n: int = PROFILE_POINTS,
) -> np.ndarray:
    """Distance (n,) between an executed and a reference TCP trajectory at the same
    normalised times."""
    return np.linalg.norm(resample(t_exec, P_exec, n) - resample(t_ref, P_ref, n), axis=1)


def condition_numbers(robot, Q: np.ndarray) -> np.ndarray:
    """lambda_max / lambda_min of J J^T (the paper's w_lambda) at each sample (N,), from the
    singular values of J (`robots.kinematics.manipulability_of`: accurate up to the
    singularity, where forming J J^T would square the rounding)."""
    Q = np.asarray(Q, float).reshape(-1, 6)
    kin = robot.kinematics
    return np.array([kin.manipulability(q).condition_number for q in Q], dtype=float)


def condition_profile(robot, t: np.ndarray, Q: np.ndarray, n: int = PROFILE_POINTS):
    """The condition number over normalised time (n,)."""
    return resample(t, condition_numbers(robot, Q)[:, None], n)[:, 0]


def band(profiles: list[np.ndarray]) -> dict:
    """Mean and standard deviation (population, ddof 0) across trials at each point."""
    P = np.asarray(profiles, float)
    n = P.shape[1] if P.ndim == 2 else PROFILE_POINTS
    return {
        "s": np.linspace(0.0, 1.0, n).tolist(),
        "mean": P.mean(axis=0).tolist(),
        "std": P.std(axis=0).tolist(),
    }
