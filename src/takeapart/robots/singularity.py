"""Singularity measures of many configurations at once, in numpy: the TCP Jacobian, the
condition number lambda_max / lambda_min of J J^T and its gradient in joint space.

The measure is the one the case studies report (`RobotKinematics.manipulability`,
`experiments.metrics.condition_numbers`: (sigma_max / sigma_min)^2 of the 6x6 world-aligned
TCP Jacobian, rows (v, omega)), batched so that the planner's validity can check every state
it samples and the avoidance can take a gradient every control cycle. Tested against
Pinocchio's Jacobian and `manipulability_of`.

The Jacobian of a revolute chain: column i is (z_i x (p_tcp - o_i), z_i) with z_i and o_i
joint i's axis and a point on it (the link frames of `BatchFK`, whose z axes are the joint
axes). The condition number does not change under a rotation of the world (both row blocks
turn alike), so the base frame is as good as the world's.
"""

from __future__ import annotations

import numpy as np

from takeapart.robots.batch_fk import BatchFK

CONDITION_INF = 1e300  # what a rank-deficient Jacobian reports (finite, for the arithmetic)


class SingularityMeasure:
    """Batched J, condition numbers and d log(cond) / dq of one arm with its tool."""

    def __init__(self, params, T_flange_tcp: np.ndarray):
        self._fk = BatchFK(params, np.eye(4))
        self._T_flange_tcp = np.asarray(T_flange_tcp, dtype=float)

    @classmethod
    def of(cls, robot) -> SingularityMeasure:
        """For a `CellRobot` (its parameters and tool)."""
        return cls(robot.params, robot.tool.T_flange_tcp)

    def jacobians(self, Q: np.ndarray) -> np.ndarray:
        """(N, 6, 6) TCP Jacobians in the base frame, rows (v, omega)."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        T = self._fk.link_poses(Q)  # (N, 8, 4, 4): links 1..6 carry joints 1..6
        p = (T[:, 7] @ self._T_flange_tcp)[:, :3, 3]
        z = T[:, 1:7, :3, 2]  # (N, 6, 3)
        o = T[:, 1:7, :3, 3]
        J = np.empty((len(Q), 6, 6))
        J[:, :3, :] = np.cross(z, p[:, None, :] - o).transpose(0, 2, 1)
        J[:, 3:, :] = z.transpose(0, 2, 1)
        return J

    def condition_numbers(self, Q: np.ndarray) -> np.ndarray:
        """(N,) lambda_max / lambda_min of J J^T = (sigma_max / sigma_min)^2."""
        s = np.linalg.svd(self.jacobians(Q), compute_uv=False)
        with np.errstate(divide="ignore", over="ignore"):
            r = s[:, 0] / s[:, -1]
            c = np.where(s[:, -1] > 0.0, r * r, np.inf)
        return np.minimum(c, CONDITION_INF)

    def log_condition_gradient(self, q: np.ndarray, h: float = 1e-5) -> tuple[float, np.ndarray]:
        """(log cond(q), d log cond / dq (6,)) by central differences (one batch of 13)."""
        q = np.asarray(q, dtype=float)
        E = np.eye(6) * h
        Q = np.vstack([q[None], q + E, q - E])
        lc = np.log(self.condition_numbers(Q))
        return float(lc[0]), (lc[1:7] - lc[7:13]) / (2.0 * h)
