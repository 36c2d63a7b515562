"""The GMM-informed state samplers of Algorithm 1, as OMPL 1.7 `StateSampler`s.

Written by hand: no library samples configurations whose forward kinematics lie in a learned
Cartesian region (OMPL's informed samplers know path-length ellipsoids, not mixtures; MoveIt's
constraint samplers know boxes and orientation tolerances, not TP-GMMs). RRTConnect calls only
`sampleUniform`, so that is where the region Q enters (shared/STACK.md: a Python
`ob.StateSampler` handed out through `space.setStateSamplerAllocator`; every instance handed to
OMPL is kept referenced here).

Q lives in the robot's base frame (`takeapart.learning.frames`), so the TCP is computed in the
base frame (the batched DH product with an identity base placement).

- `RejectionSampler` (the paper's): q uniform within the joint limits, kept when the TCP of
  FK(q) is in Q. Drawn in batches of `batch` configurations (one batched FK and one
  membership test per batch), served one at a time.
- `EfficientSampler`: a point p in Q (`RegionQ.sample`: a component by weight, its Gaussian
  truncated to the ellipsoid), the phase s of p along the start-goal segment (projection,
  clipped to [0, 1]), the orientation R(s) = R_s exp(s log(R_s^T R_g)) (the geodesic between
  the start and goal TCP orientations), analytic IK of that pose (`ur_analytic_ik`, about 6 us a
  pose, called directly) and, of its branches (with 2 pi shifts), the one nearest the joint-space
  interpolation q_s + s (q_g - q_s) at the same phase: the branch the start and goal share.
  Kept when valid in the fast scene (one batched check per batch). So its samples map through FK
  into Q (exactly: IK is verified to 1e-6 m) and are collision-free. Batches grow from 4 to 64
  draws: RRTConnect usually connects after a few samples, later batches amortise the overhead.
- `UniformSampler`: uniform within the joint limits from a numpy Generator: OMPL's default
  distribution, but seeded like everything else (the default planner uses it, so both planners
  draw from the same kind of source).

The uniform share. With probability `uniform_share` (default 0.1, the authors' later study's
"10 % uniform exploration") a sample is plain uniform. Every open set of the configuration
space then keeps a positive sampling density, so RRTConnect stays probabilistically complete
when Q holds no solution (a Q out of reach, inside an obstacle, or on the wrong side of the
other robot); the test suite plans with such a Q. Since RRTConnect asks for samples only while
its trees are apart, the number served is a clock of failure: the share doubles after every
`ESCALATE_EVERY` (50) samples, up to `MAX_UNIFORM_SHARE` (0.5). A query that Q serves well
(most connect within a handful of samples) never sees more than 10 %; one whose corridor is
blocked (the other robot parked in it) degrades to half-uniform sampling instead of paying ten
uniform-equivalent iterations per useful one. When a batch of the informed distribution yields
nothing `max_empty_batches` times in a row (Q out of reach), the sampler stops trying and
serves uniform samples only (`exhausted` is reported).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import ur_analytic_ik
from ompl import base as ob

from takeapart.learning.region import RegionQ
from takeapart.planning.validity import FastValidity
from takeapart.robots.batch_fk import BatchFK
from takeapart.world.cell import CellRobot

DEFAULT_UNIFORM_SHARE = 0.1
ESCALATE_EVERY = 50
MAX_UNIFORM_SHARE = 0.5
IK_TOLERANCE_M = 1e-6
_TWO_PI = 2.0 * np.pi


@dataclass
class SamplerStats:
    served: int = 0
    uniform: int = 0
    informed: int = 0
    drawn: int = 0  # candidates drawn for the informed distribution
    accepted: int = 0  # of those, kept
    exhausted: bool = False

    @property
    def acceptance(self) -> float:
        return self.accepted / self.drawn if self.drawn else float("nan")


def _write(state, q: np.ndarray) -> None:
    for i in range(6):
        state[i] = float(q[i])


def _read(state) -> np.ndarray:
    return np.array([state[i] for i in range(6)])


def _so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector of a rotation matrix (numerically safe near 0 and pi)."""
    c = np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)
    th = float(np.arccos(c))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-9:
        return 0.5 * w
    if np.pi - th < 1e-6:
        # axis from the symmetric part: R = 2 a a^T - I
        a = np.sqrt(np.maximum(0.5 * (np.diag(R) + 1.0), 0.0))
        k = int(np.argmax(a))
        a = (R[:, k] + np.eye(3)[k]) / (2.0 * a[k])
        return th * a / np.linalg.norm(a)
    return th / (2.0 * np.sin(th)) * w


def _so3_exp(W: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of rotation vectors (N, 3) (Rodrigues)."""
    th = np.linalg.norm(W, axis=1)
    k = W / np.where(th > 1e-12, th, 1.0)[:, None]
    K = np.zeros((len(W), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    s, c = np.sin(th)[:, None, None], np.cos(th)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


class _BaseSampler(ob.StateSampler):
    """Shared plumbing: bounds, the uniform share, a buffer of informed samples."""

    def __init__(
        self,
        space: ob.StateSpace,
        lower: np.ndarray,
        upper: np.ndarray,
        rng: np.random.Generator,
        uniform_share: float,
        batch: int,
        max_empty_batches: int,
        batch_min: int = 4,
    ):
        super().__init__(space)
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.rng = rng
        self.uniform_share = float(uniform_share)
        self.max_uniform_share = max(self.uniform_share, MAX_UNIFORM_SHARE)
        self.escalate_every = ESCALATE_EVERY
        self.batch = int(batch)
        self._size = max(1, min(int(batch_min), self.batch))
        self.max_empty_batches = int(max_empty_batches)
        self.stats = SamplerStats()
        self._buffer = np.zeros((0, 6))
        self._next = 0
        self._empty = 0

    def uniform(self, n: int = 1) -> np.ndarray:
        return self.rng.uniform(self.lower, self.upper, (n, 6))

    def _draw_informed(self) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def share(self) -> float:
        """The current uniform share: `uniform_share`, doubled after every `escalate_every`
        samples served, up to `max_uniform_share`."""
        k = self.stats.served // self.escalate_every if self.escalate_every > 0 else 0
        return min(self.max_uniform_share, self.uniform_share * 2.0 ** min(k, 30))

    def next_q(self) -> np.ndarray:
        self.stats.served += 1
        if self.stats.exhausted or self.rng.random() < self.share():
            self.stats.uniform += 1
            return self.uniform()[0]
        while self._next >= len(self._buffer):
            got = self._draw_informed()
            # batches grow from `batch_min` to `batch`: RRTConnect often needs only a few
            # samples, later draws amortise the per-batch overhead
            self._size = min(2 * self._size, self.batch)
            if len(got) == 0:
                self._empty += 1
                if self._empty >= self.max_empty_batches:
                    self.stats.exhausted = True
                    self.stats.uniform += 1
                    return self.uniform()[0]
                continue
            self._empty = 0
            self._buffer, self._next = got, 0
        q = self._buffer[self._next]
        self._next += 1
        self.stats.informed += 1
        return q

    # -- OMPL's interface -------------------------------------------------------------------
    def sampleUniform(self, state) -> None:
        _write(state, self.next_q())

    def sampleUniformNear(self, state, near, distance) -> None:
        c = _read(near)
        q = c + self.rng.uniform(-distance, distance, 6)
        _write(state, np.clip(q, self.lower, self.upper))

    def sampleGaussian(self, state, mean, std_dev) -> None:
        c = _read(mean)
        q = c + self.rng.normal(0.0, std_dev, 6)
        _write(state, np.clip(q, self.lower, self.upper))


class UniformSampler(_BaseSampler):
    """Uniform within the joint limits (OMPL's default distribution, numpy-seeded)."""

    def __init__(self, space, lower, upper, rng: np.random.Generator):
        super().__init__(space, lower, upper, rng, 1.0, 1, 1)

    def next_q(self) -> np.ndarray:
        self.stats.served += 1
        self.stats.uniform += 1
        return self.uniform()[0]


class _BaseFrame:
    """TCP positions in the robot's base frame from joint configurations, batched."""

    def __init__(self, robot: CellRobot):
        self.fk = BatchFK(robot.params, np.eye(4))
        self.T_flange_tcp = robot.tool.T_flange_tcp

    def tcp(self, Q: np.ndarray) -> np.ndarray:
        F = self.fk.link_poses(Q)[:, 7]
        return F[:, :3, :3] @ self.T_flange_tcp[:3, 3] + F[:, :3, 3]


class RejectionSampler(_BaseSampler):
    """The paper's sampler: uniform q kept when FK(q)'s TCP lies in Q (base frame)."""

    def __init__(
        self,
        space,
        robot: CellRobot,
        region: RegionQ,
        rng: np.random.Generator,
        uniform_share: float = DEFAULT_UNIFORM_SHARE,
        batch: int = 512,
        max_empty_batches: int = 40,
    ):
        p = robot.params
        super().__init__(space, p.lower, p.upper, rng, uniform_share, batch, max_empty_batches)
        self.region = region
        self.frame = _BaseFrame(robot)
        self._box = region.bounds()

    def _draw_informed(self) -> np.ndarray:
        Q = self.uniform(self.batch)  # the full batch: acceptance is well under 1 %
        P = self.frame.tcp(Q)
        self.stats.drawn += len(Q)
        pre = np.all((P >= self._box[0]) & (P <= self._box[1]), axis=1)
        keep = np.zeros(len(Q), dtype=bool)
        if pre.any():
            keep[pre] = self.region.contains(P[pre])
        self.stats.accepted += int(keep.sum())
        return Q[keep]


class EfficientSampler(_BaseSampler):
    """A point in Q, the interpolated orientation, IK nearest the interpolated configuration,
    kept when valid (see the module docstring)."""

    def __init__(
        self,
        space,
        robot: CellRobot,
        region: RegionQ,
        validity: FastValidity,
        q_start: np.ndarray,
        q_goal: np.ndarray,
        rng: np.random.Generator,
        uniform_share: float = DEFAULT_UNIFORM_SHARE,
        batch: int = 64,
        max_empty_batches: int = 12,
    ):
        p = robot.params
        super().__init__(space, p.lower, p.upper, rng, uniform_share, batch, max_empty_batches)
        self.region = region
        self.validity = validity
        self.robot = robot
        try:
            self._solver = getattr(ur_analytic_ik, p.model)
        except AttributeError:
            raise ValueError(f"ur-analytic-ik has no model '{p.model}'") from None
        self.frame = _BaseFrame(robot)
        self.q_start = np.asarray(q_start, dtype=float)
        self.q_goal = np.asarray(q_goal, dtype=float)
        T_tcp_flange = np.linalg.inv(robot.tool.T_flange_tcp)
        F0 = self.frame.fk.link_poses(np.stack([self.q_start, self.q_goal]))[:, 7]
        T0 = F0 @ robot.tool.T_flange_tcp  # start and goal TCP in the base frame
        self.p_start, self.p_goal = T0[0, :3, 3], T0[1, :3, 3]
        self.R_start = T0[0, :3, :3]
        self.w_rel = _so3_log(T0[0, :3, :3].T @ T0[1, :3, :3])
        self._T_tcp_flange = T_tcp_flange

    def poses(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(T_base_flange (N, 4, 4), phase s (N,)) for TCP points P (N, 3)."""
        d = self.p_goal - self.p_start
        dd = float(d @ d)
        s = np.clip((P - self.p_start) @ d / dd, 0.0, 1.0) if dd > 1e-12 else np.zeros(len(P))
        R = self.R_start @ _so3_exp(s[:, None] * self.w_rel)
        T = np.tile(np.eye(4), (len(P), 1, 1))
        T[:, :3, :3] = R
        T[:, :3, 3] = P
        return T @ self._T_tcp_flange, s

    def ik_nearest(self, T_base_flange: np.ndarray, q_ref: np.ndarray) -> np.ndarray | None:
        """The IK solution (2 pi shifts included, within limits) nearest q_ref, or None."""
        raw = self._solver.inverse_kinematics(np.ascontiguousarray(T_base_flange))
        if not raw:
            return None
        S = np.asarray(raw, dtype=float).reshape(-1, 6)
        S = S[np.all(np.isfinite(S), axis=1)]
        if len(S) == 0:
            return None
        # the 2 pi shift nearest q_ref, joint by joint, within the limits
        cand = S[:, :, None] + np.array([-_TWO_PI, 0.0, _TWO_PI])
        inside = (cand >= self.lower[None, :, None]) & (cand <= self.upper[None, :, None])
        dist = np.where(inside, np.abs(cand - q_ref[None, :, None]), np.inf)
        k = dist.argmin(axis=2)
        best = np.take_along_axis(cand, k[..., None], axis=2)[..., 0]
        ok = np.isfinite(np.take_along_axis(dist, k[..., None], axis=2)[..., 0]).all(axis=1)
        if not ok.any():
            return None
        best = best[ok]
        return best[int(np.argmin(np.linalg.norm(best - q_ref, axis=1)))]

    def _references(self, s: np.ndarray) -> np.ndarray:
        """The IK reference of each drawn point (n, 6): the straight joint line at the
        point's phase (the joint-interpolation prior)."""
        return self.q_start + s[:, None] * (self.q_goal - self.q_start)

    def _draw_informed(self) -> np.ndarray:
        P = self.region.sample(self._size, self.rng)
        T, s = self.poses(P)
        refs = self._references(np.asarray(s, dtype=float))
        out, idx = [], []
        for i in range(len(P)):
            q = self.ik_nearest(T[i], refs[i])
            if q is not None:
                out.append(q)
                idx.append(i)
        self.stats.drawn += len(P)
        if not out:
            return np.zeros((0, 6))
        Q = np.asarray(out)
        # verify IK by FK (the solver can return near-misses at the edge of the workspace):
        # the TCP must land on the drawn point of Q
        err = np.linalg.norm(self.frame.tcp(Q) - P[idx], axis=1)
        Q = Q[err <= IK_TOLERANCE_M]
        Q = Q[self.validity.valid(Q)]
        self.stats.accepted += len(Q)
        return Q


class RegionSampler(EfficientSampler):
    """Algorithm 1's sampler, exact: a point p in Q, the orientation on the start-goal
    geodesic at p's phase, and of the IK branches (2 pi shifts included, within limits) the
    one nearest a tree root, q_s or q_g drawn at random for each sample, kept when FK(q) is p
    (to 1e-6 m) and q is valid. Every sample's TCP lies in Q. Unlike `EfficientSampler` it
    has no joint-interpolation prior: RRTConnect grows its trees from q_s and q_g, and a
    sample on another branch than both could only be joined by a path through a singular
    configuration, so the roots' branches are the ones worth sampling."""

    def _references(self, s: np.ndarray) -> np.ndarray:
        """q_s or q_g, drawn at random for each point (one `rng.random` per point)."""
        use_goal = self.rng.random(len(s)) < 0.5
        return np.where(use_goal[:, None], self.q_goal, self.q_start)


SAMPLERS = ("rejection", "efficient", "region")


class SamplerAllocator:
    """Hands OMPL one sampler per request and keeps every instance referenced."""

    def __init__(self, make):
        self._make = make
        self.instances: list[_BaseSampler] = []
        self.allocator = ob.StateSamplerAllocator(self._alloc)

    def _alloc(self, space):
        s = self._make(space)
        self.instances.append(s)
        return s

    def stats(self) -> SamplerStats:
        total = SamplerStats()
        for s in self.instances:
            st = s.stats
            total.served += st.served
            total.uniform += st.uniform
            total.informed += st.informed
            total.drawn += st.drawn
            total.accepted += st.accepted
            total.exhausted = total.exhausted or st.exhausted
        return total
