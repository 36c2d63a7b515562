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

    def flange_target(self, T_world_tcp: np.ndarray) -> np.ndarray:
        """T_base_flange for a TCP target in the world."""
        return self._T_base_world @ np.asarray(T_world_tcp, dtype=float) @ self._T_tcp_flange

    def solve_wrapped(self, T_world_tcp: np.ndarray) -> list[np.ndarray]:
        """The distinct analytic solutions in (-pi, pi], each verified by FK."""
        T = np.ascontiguousarray(self.flange_target(T_world_tcp))
        sols = []
        for q in self._solver.inverse_kinematics(T):
            q = np.asarray(q, dtype=float)
            if not np.all(np.isfinite(q)):
                continue
            q = (q + np.pi) % _TWO_PI - np.pi
            if any(np.allclose(q, s, atol=1e-9) for s in sols):
                continue
            if self._error(q, T_world_tcp) <= self.tolerance:
                sols.append(q)
        return sols

    def _error(self, q: np.ndarray, T_world_tcp: np.ndarray) -> float:
        T = self.kin.fk(q)
        dp = np.linalg.norm(T[:3, 3] - T_world_tcp[:3, 3])
        dR = np.linalg.norm(T[:3, :3] - T_world_tcp[:3, :3])
        return float(max(dp, dR))

    def _shifts(self, qi: float, lo: float, hi: float) -> list[float]:
        return [v for v in (qi - _TWO_PI, qi, qi + _TWO_PI) if lo - 1e-12 <= v <= hi + 1e-12]

    def solve_all(self, T_world_tcp: np.ndarray) -> np.ndarray:
        """Every IK solution within the joint limits, shape (n, 6)."""
        lo, hi = self.kin.lower, self.kin.upper
        out = []
        for q in self.solve_wrapped(T_world_tcp):
            options = [self._shifts(q[i], lo[i], hi[i]) for i in range(6)]
            out.extend(itertools.product(*options))
        return np.asarray(out, dtype=float).reshape(-1, 6)

    def nearest_equivalent(self, q: np.ndarray, q_ref: np.ndarray) -> np.ndarray | None:
        """The 2 pi shift of q nearest q_ref, joint by joint, within limits (None if none)."""
        lo, hi = self.kin.lower, self.kin.upper
        out = np.empty(6)
        for i in range(6):
            opts = self._shifts(q[i], lo[i], hi[i])
            if not opts:
                return None
            out[i] = min(opts, key=lambda v, i=i: abs(v - q_ref[i]))
        return out

    def solve_nearest(self, T_world_tcp: np.ndarray, q_ref: np.ndarray) -> np.ndarray | None:
        """The solution within limits nearest q_ref (Euclidean in joint space), or None."""
        q_ref = np.asarray(q_ref, dtype=float)
        best, best_d = None, np.inf
        for q in self.solve_wrapped(T_world_tcp):
            cand = self.nearest_equivalent(q, q_ref)
            if cand is None:
                continue
            d = float(np.linalg.norm(cand - q_ref))
            if d < best_d:
                best, best_d = cand, d
        return best

    def solve_sorted(self, T_world_tcp: np.ndarray, q_ref: np.ndarray) -> list[np.ndarray]:
        """One solution per analytic branch (its shift nearest q_ref), nearest first."""
        q_ref = np.asarray(q_ref, dtype=float)
        cands = []
        for q in self.solve_wrapped(T_world_tcp):
            cand = self.nearest_equivalent(q, q_ref)
            if cand is not None:
                cands.append(cand)
        return sorted(cands, key=lambda c: float(np.linalg.norm(c - q_ref)))
