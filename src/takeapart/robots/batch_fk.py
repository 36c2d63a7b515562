"""Forward kinematics of many configurations at once, in numpy.

The planner's edge checks and the monitor need the link poses of hundreds of configurations
per call; one Pinocchio call per configuration costs microseconds of Python overhead each,
while the DH product vectorised over N configurations costs a few 4x4 products per link for
all of them together. Tested against `RobotKinematics.link_poses`.
"""

from __future__ import annotations

import numpy as np

from takeapart.robots.ur_params import URParameters


def _fixed(d: float, a: float, alpha: float) -> np.ndarray:
    ca, sa = np.cos(alpha), np.sin(alpha)
    return np.array([[1.0, 0, 0, a], [0, ca, -sa, 0], [0, sa, ca, d], [0, 0, 0, 1.0]])


class BatchFK:
    """World poses of the 8 collision links (base, six links, tool = flange) for (N, 6) q."""

    def __init__(self, params: URParameters, T_world_base: np.ndarray):
        self.T_world_base = np.asarray(T_world_base, dtype=float)
        self._fixed = [_fixed(params.d[i], params.a[i], params.alpha[i]) for i in range(6)]

    def link_poses(self, q: np.ndarray) -> np.ndarray:
        q = np.atleast_2d(np.asarray(q, dtype=float))
        n = q.shape[0]
        out = np.empty((n, 8, 4, 4))
        out[:, 0] = self.T_world_base
        T = np.broadcast_to(self.T_world_base, (n, 4, 4)).copy()
        Rz = np.zeros((n, 4, 4))
        Rz[:, 2, 2] = 1.0
        Rz[:, 3, 3] = 1.0
        for i in range(6):
            c, s = np.cos(q[:, i]), np.sin(q[:, i])
            Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1] = c, -s, s, c
            T = T @ Rz  # link i+1's frame: DH frame i turned by joint i+1
            out[:, i + 1] = T
            T = T @ self._fixed[i]
        out[:, 7] = T  # the flange (the tool link's frame)
        return out
