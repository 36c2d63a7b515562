"""Analytic inverse kinematics of the UR family, through `ur-analytic-ik`.

`ur-analytic-ik` solves the flange pose in the DH base frame (up to 8 solutions, wrapped to
(-pi, pi]). With +-2 pi joint ranges each wrapped solution stands for up to 2^6 joint vectors
(every joint may take q or q -+ 2 pi); `solve_all` returns every one of them that lies within
the limits, `solve_nearest` the one closest to a given configuration (joint by joint, the
2 pi shift that is nearest, which is exact because the distance is separable).
"""

from __future__ import annotations

import itertools

import numpy as np
import ur_analytic_ik

from takeapart.robots.batch_fk import BatchFK
from takeapart.robots.kinematics import RobotKinematics

_TWO_PI = 2.0 * np.pi


class AnalyticIK:
    """IK for a `RobotKinematics` (its base placement and TCP are taken into account)."""

    def __init__(self, kin: RobotKinematics, tolerance: float = 1e-4):
        self.kin = kin
        self.tolerance = tolerance
        try:
            self._solver = getattr(ur_analytic_ik, kin.params.model)
        except AttributeError:
            raise ValueError(f"ur-analytic-ik has no model '{kin.params.model}'") from None
        self._T_base_world = np.linalg.inv(kin.T_world_base)
        self._T_tcp_flange = np.linalg.inv(kin.tool.T_flange_tcp)
        self._fk = BatchFK(kin.params, kin.T_world_base)

    def flange_target(self, T_world_tcp: np.ndarray) -> np.ndarray:
        """T_base_flange for a TCP target in the world."""
        return self._T_base_world @ np.asarray(T_world_tcp, dtype=float) @ self._T_tcp_flange

    def solve_wrapped(self, T_world_tcp: np.ndarray) -> np.ndarray:
        """The distinct analytic solutions in [-pi, pi), each verified by FK, shape (n, 6)."""
        T_world_tcp = np.asarray(T_world_tcp, dtype=float)
        T = np.ascontiguousarray(self.flange_target(T_world_tcp))
        raw = self._solver.inverse_kinematics(T)
        if not raw:
            return np.zeros((0, 6))
        Q = np.asarray(raw, dtype=float).reshape(-1, 6)
        Q = Q[np.all(np.isfinite(Q), axis=1)]
        Q = (Q + np.pi) % _TWO_PI - np.pi
        if len(Q) == 0:
            return Q
        # verify all branches at once with the batched FK (flange = link 7)
        F = self._fk.link_poses(Q)[:, 7] @ self.kin.tool.T_flange_tcp
        err = np.maximum(
            np.abs(F[:, :3, 3] - T_world_tcp[:3, 3]).max(axis=1),
            np.abs(F[:, :3, :3] - T_world_tcp[:3, :3]).max(axis=(1, 2)),
        )
        Q = Q[err <= self.tolerance]
        # drop duplicates (the solver repeats branches at singular wrists)
        if len(Q) > 1:
            _, first = np.unique(np.round(Q, 9), axis=0, return_index=True)
            Q = Q[np.sort(first)]
        return Q

    @staticmethod
    def _shifts(qi: float, lo: float, hi: float) -> list[float]:
        return [v for v in (qi - _TWO_PI, qi, qi + _TWO_PI) if lo - 1e-12 <= v <= hi + 1e-12]

    def solve_all(self, T_world_tcp: np.ndarray) -> np.ndarray:
        """Every IK solution within the joint limits, shape (n, 6)."""
        lo, hi = self.kin.lower, self.kin.upper
        out = []
        for q in self.solve_wrapped(T_world_tcp):
            options = [self._shifts(q[i], lo[i], hi[i]) for i in range(6)]
            out.extend(itertools.product(*options))
        return np.asarray(out, dtype=float).reshape(-1, 6)

    def nearest_equivalents(
        self, Q: np.ndarray, q_ref: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """For each row of Q, the 2 pi shift nearest q_ref joint by joint (exact, since the
        distance is separable), and whether it lies within the limits."""
        Q = np.atleast_2d(Q)
        shifts = np.array([-_TWO_PI, 0.0, _TWO_PI])
        cand = Q[:, :, None] + shifts  # (n, 6, 3)
        lo, hi = self.kin.lower[None, :, None], self.kin.upper[None, :, None]
        ok = (cand >= lo - 1e-12) & (cand <= hi + 1e-12)
        dist = np.where(ok, np.abs(cand - q_ref[None, :, None]), np.inf)
        k = dist.argmin(axis=2)
        best = np.take_along_axis(cand, k[..., None], axis=2)[..., 0]
        valid = np.isfinite(np.take_along_axis(dist, k[..., None], axis=2)[..., 0]).all(axis=1)
        return best, valid

    def nearest_equivalent(self, q: np.ndarray, q_ref: np.ndarray) -> np.ndarray | None:
        """The 2 pi shift of q nearest q_ref, joint by joint, within limits (None if none)."""
        best, valid = self.nearest_equivalents(np.asarray(q, float)[None], np.asarray(q_ref, float))
        return best[0] if valid[0] else None

    def solve_sorted(self, T_world_tcp: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
        """One solution per analytic branch (its shift nearest q_ref), nearest first, (n, 6)."""
        q_ref = np.asarray(q_ref, dtype=float)
        Q = self.solve_wrapped(T_world_tcp)
        if len(Q) == 0:
            return Q
        best, valid = self.nearest_equivalents(Q, q_ref)
        best = best[valid]
        return best[np.argsort(np.linalg.norm(best - q_ref, axis=1), kind="stable")]

    def solve_nearest(self, T_world_tcp: np.ndarray, q_ref: np.ndarray) -> np.ndarray | None:
        """The solution within limits nearest q_ref (Euclidean in joint space), or None."""
        sols = self.solve_sorted(T_world_tcp, q_ref)
        return sols[0] if len(sols) else None
