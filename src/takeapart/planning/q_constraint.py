"""Algorithm 1's "X in Q" as a planning constraint: states and edges whose TCP stays in Q.

The paper's GMM-informed Bi-RRT returns "a feasible path X in Q". Sampling in Q alone does
not give that: RRTConnect joins samples by straight joint-space edges and steps of its range,
whose TCP can swing out of Q (the issue measured 1-12 % of a path in Q). So the GMM planner's
default (`sampler="region"`) also constrains the edges. `RegionConstraint` is the set

    Q' = Q  U  T  U  B(p_start, r_start)  U  B(p_goal, r_goal)   (TCP positions, base frame)

T is the tube of the reproduced trajectory: the union over the phase of the GMR Gaussians
N(mu_t, Sigma_t) (`RegionQ.reference_path`, `TUBE_POINTS` phases) with Q's bound. The union
of the time-marginal components alone need not be connected (at the 95 % bound, neighbouring
ellipsoids can leave a gap), so a path from start to goal inside Q alone may not exist even
in an empty cell; the GMR tube joins them along the demonstrated motion (it is the
high-likelihood region of the reproduced trajectory distribution over time). A ball is
present only when its end lies outside Q, with the radius the distance from that end to Q
(to the nearest component's ellipsoid, exact, plus `ENTRY_MARGIN_M`): the start and the
goal poses are given, Q is learned, and the path must be allowed to enter and leave it.
`ConstrainedValidity` wraps the planner's `FastValidity`: a state is valid when it is
collision-free and its TCP is in Q', an edge when it is collision-free and its TCP, sampled
every `step_m` (1 cm) of the arm's motion (`reach.densify`), stays in Q'. Everything OMPL
checks goes through it, the simplifier's shortcuts included (`simplifySolution` checks each
shortcut with the same motion validator), so a simplified path stays in Q' as well; the
planner re-checks it densely (`in_q`) and falls back to the raw path if not.

"As far as validity allows": when no path in Q' is found within its share of the time limit
(Q blocked by an obstacle, or out of reach), the planner searches again without the
constraint and says so (`q_relaxed`).
"""

from __future__ import annotations

import numpy as np

from takeapart.learning.region import RegionQ
from takeapart.planning.reach import densify
from takeapart.planning.validity import FastValidity
from takeapart.robots.batch_fk import BatchFK
from takeapart.world.cell import CellRobot

ENTRY_MARGIN_M = 0.03
STEP_M = 0.01
TUBE_POINTS = 60


class TCPFrame:
    """TCP positions in the robot's base frame from joint configurations, batched."""

    def __init__(self, robot: CellRobot):
        self.fk = BatchFK(robot.params, np.eye(4))
        self.T_flange_tcp = robot.tool.T_flange_tcp

    def tcp(self, Q: np.ndarray) -> np.ndarray:
        F = self.fk.link_poses(np.atleast_2d(Q))[:, 7]
        return F[:, :3, :3] @ self.T_flange_tcp[:3, 3] + F[:, :3, 3]


def ellipsoid_distance(p: np.ndarray, mean: np.ndarray, cov: np.ndarray, bound_sq: float) -> float:
    """Euclidean distance from p to the ellipsoid (x - mean)^T cov^-1 (x - mean) <= bound_sq
    (0 inside). In the eigenframe with semi-axes a_i the nearest point is
    x_i = a_i^2 y_i / (a_i^2 + t), with t >= 0 the root of sum (a_i y_i / (a_i^2 + t))^2 = 1
    (decreasing in t; bisection to 1e-12 relative)."""
    lam, V = np.linalg.eigh(np.asarray(cov, dtype=float))
    a2 = bound_sq * np.maximum(lam, 1e-300)
    y = V.T @ (np.asarray(p, dtype=float) - mean)
    if float(np.sum(y * y / a2)) <= 1.0:
        return 0.0

    def g(t: float) -> float:
        return float(np.sum(a2 * y * y / (a2 + t) ** 2)) - 1.0

    lo, hi = 0.0, float(np.sqrt(a2.max()) * np.linalg.norm(y)) + 1.0
    while g(hi) > 0:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if g(mid) > 0:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-12 * max(hi, 1e-12):
            break
    x = a2 * y / (a2 + hi)
    return float(np.linalg.norm(y - x))


def entry_radius(region: RegionQ, p: np.ndarray, tube: RegionQ | None = None) -> float:
    """0 when p is in Q (or the tube), else the distance from p to Q (the nearest component
    ellipsoid, exact) plus the margin."""
    p = np.asarray(p, dtype=float)
    if region.contains(p) or (tube is not None and tube.contains(p)):
        return 0.0
    d = min(
        ellipsoid_distance(p, m, c, region.bound_sq)
        for m, c in zip(region.means, region.covariances, strict=True)
    )
    return d + ENTRY_MARGIN_M


class RegionConstraint:
    """Membership in Q' (see the module docstring) for TCP points and configurations."""

    def __init__(self, robot: CellRobot, region: RegionQ, q_start: np.ndarray, q_goal: np.ndarray):
        self.region = region
        self.tube = None
        if region.gmm is not None:
            ref = region.reference_path(TUBE_POINTS)
            self.tube = RegionQ(np.full(len(ref.means), 1.0 / len(ref.means)), ref.means,
                                ref.covariances, region.bound_sq)  # fmt: skip
        self.frame = TCPFrame(robot)
        ends = self.frame.tcp(np.stack([np.asarray(q_start, float), np.asarray(q_goal, float)]))
        self.centres = ends
        self.radii = np.array([entry_radius(region, e, self.tube) for e in ends])

    def contains_points(self, P: np.ndarray) -> np.ndarray:
        P = np.atleast_2d(P)
        ok = np.asarray(self.region.contains(P), dtype=bool)
        if self.tube is not None:
            ok |= np.asarray(self.tube.contains(P), dtype=bool)
        for c, r in zip(self.centres, self.radii, strict=True):
            if r > 0:
                ok |= np.linalg.norm(P - c, axis=1) <= r
        return ok

    def contains(self, Q: np.ndarray) -> np.ndarray:
        return self.contains_points(self.frame.tcp(Q))


class ConstrainedValidity:
    """A `FastValidity` with the Q' constraint on states and edges (duck-typed for
    `RRTConnectQuery`: `lower`, `upper`, `is_valid`, `check_edge`)."""

    def __init__(
        self, validity: FastValidity, constraint: RegionConstraint, step_m: float = STEP_M
    ):
        self.validity = validity
        self.constraint = constraint
        self.lower, self.upper = validity.lower, validity.upper
        self.step_m = float(step_m)
        self.edges_out_of_q = 0

    def in_q(self, path: np.ndarray) -> bool:
        """Whether the path's TCP, sampled every `step_m` of the arm's motion, stays in Q'."""
        dense = densify(np.atleast_2d(path), self.validity.R, self.step_m)
        return bool(self.constraint.contains(dense).all())

    def is_valid(self, q: np.ndarray) -> bool:
        return bool(self.constraint.contains(q)[0]) and self.validity.is_valid(q)

    def check_edge(self, a: np.ndarray, b: np.ndarray) -> bool:
        if not self.in_q(np.stack([a, b])):
            self.edges_out_of_q += 1
            return False
        return self.validity.check_edge(a, b)

    def path_ok(self, path: np.ndarray) -> bool:
        return self.in_q(path) and self.validity.check_path(path)[0]
