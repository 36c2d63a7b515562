"""State and motion validity for the planners: d_total >= d_min along the whole motion.

Why this module exists. OMPL checks an edge by sampling it at a fixed resolution, a fraction of
the space's extent: with +-2 pi joint bounds that is about 0.29 rad between checks, far too
coarse for an arm whose tool moves 1.9 m per radian of the base joint (shared/STACK.md: 4 of 30
raw paths were in collision). Here every edge is checked in a few batched calls, with a
*certificate* that holds for the exact planning scene between the checked states (hand-written:
OMPL's and MoveIt's discrete motion validators only sample at a resolution).

The displacement bounds (the arm's geometry). A joint step dq moves no point of the arm (links,
tool, camera housing, held part) by more than

    B(dq) = sum_j R_j |dq_j|,

where R_j bounds the distance of any point distal to joint j from joint j's axis (from the DH
chain by the triangle inequality: |a_j| plus the lengths of the following DH offsets plus the
capsule's extent in its link frame; DH d_j lies along the axis and does not count). The speed
of a point is sum_j r_j |dq_j/dt| <= sum_j R_j |dq_j/dt|, so along a straight joint-space
segment the displacement is at most B of the segment. From a given state the local reach r_j
(the farthest point from axis j at that state, compiled in `certify_kernels`) gives a tighter
bound: a point's distance from axis j changes by at most the displacement D itself, so
D' <= rho + S D with rho = sum r_j |dq_j|, S = sum |dq_j|, hence D(t) <= rho (e^{S t} - 1) / S
(typically 1.5-2.5 x below B for the base and shoulder joints). For a pair of the arm's own
links (a, b), seen from link a only joints a+1..b move link b, so the self distance of such a
pair changes by at most the same bounds restricted to the joints after a.

The certificate. All the exact distances (capsules against boxes, octree, replica capsules;
capsules against capsules) are 1-Lipschitz in the positions of the arm's points, so with the
fast scene's value f (a lower bound of the exact distance D, `SphereScene`) at the two ends
of an interval of displacement bound l:

    D(x) >= max(f(a) - B(a, x), f(b) - B(x, b)) >= (f(a) + f(b) - l) / 2   on the interval,

and the interval is certified (D >= d_min everywhere on it) when the distance each end's margin
f - d_min "reaches" along the edge (by the larger of the global and the local bound) covers the
interval, per group of distances with its own joints: environment and other robots (all
joints), self pairs and held part against the arm grouped by their lower link a (joints after
a). An edge whose two end
states certify it needs nothing more (most edges of a simplified path); otherwise it is first
cut as finely as its end margins suggest (`cut_factor` x the spacing at which intervals with
those end margins would certify; never coarser than `coarse_m` of displacement), so that one
batched call usually settles it; uncertified intervals are then bisected (one batched call for
all of them per round) until certified or l <= `resolution_m`. The last case is accepted
when both ends are valid (the resolution fallback): there the exact clearance is at least
d_min - resolution_m / 2. With the default 5 mm that fallback is finer than the 0.01-0.02 rad
joint steps STACK recommends (0.01 rad of the base joint moves the tool by up to 19 mm).
Any checked state below d_min rejects the edge.

The fast distances are those of `takeapart.planning.sphere_scene.SphereScene`; the self
distances and the held part's distances to the arm are re-evaluated per group from the scene's
own capsule and sphere placement (the scene gives only their minimum; the minimum over the
groups equals `SphereScene.distances_batch(Q).d_total`, tested). Why groups: the forearm-wrist 2
pair is about 4 cm apart whatever the joints do, and a held leaf cell hangs a few centimetres
from the wrist; with the all-joints bound these would cap every certified interval at a few
centimetres, while only the wrist joints can change them.

The reach bounds and `densify` are `takeapart.planning.reach`; `exact_path_clearance`
(`takeapart.planning.exact_check`) re-checks a path densely against the exact coal
`PlanningScene` (about 1 ms a state): for tests, metrics and the command line, not the
planner's inner loop. All three are importable from here too.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from takeapart.planning import certify_kernels
from takeapart.planning.condition_limit import ConditionLimit
from takeapart.planning.exact_check import ExactCheck as ExactCheck
from takeapart.planning.exact_check import exact_path_clearance as exact_path_clearance
from takeapart.planning.reach import densify as densify
from takeapart.planning.reach import joint_reach_bounds
from takeapart.planning.sphere_scene import SphereScene

DEFAULT_D_MIN = 0.01
"""Default clearance margin d_min (m) on d_total = min(d_env, d_self, d_robot)."""

DEFAULT_RESOLUTION_M = 0.005
"""Edges: the displacement bound under which an uncertified interval is accepted."""

DEFAULT_COARSE_M = 0.25
"""Edges: the displacement bound of the first cut."""

N_GROUPS = 6
"""Certificate columns: column a holds the distances that only joints a+1..6 can change
(a = the lower link of a pair: base 0 ... wrist 2 at 5); column 0 also holds the distances to
everything that does not move with the arm (static cell, map, other robots)."""


def group_weights(R: np.ndarray) -> np.ndarray:
    """(N_GROUPS, 6): row a weights joints a+1..6 by their reach bounds (row 0: all)."""
    W = np.zeros((N_GROUPS, 6))
    for a in range(N_GROUPS):
        W[a, a:] = R[a:]
    return W


@dataclass
class _Intervals:
    """Sub-intervals [t0, t1] of edges e with the margins m and local reach r at both ends."""

    e: np.ndarray
    t0: np.ndarray
    t1: np.ndarray
    m0: np.ndarray
    m1: np.ndarray
    r0: np.ndarray
    r1: np.ndarray

    def select(self, keep: np.ndarray) -> _Intervals:
        return _Intervals(*(getattr(self, f)[keep] for f in _Intervals.__dataclass_fields__))

    def split(self, tm: np.ndarray, mm: np.ndarray, rm: np.ndarray) -> _Intervals:
        """Each interval cut at tm (margins mm, reach rm there): left halves, then right."""
        c = np.concatenate
        return _Intervals(
            c([self.e, self.e]), c([self.t0, tm]), c([tm, self.t1]),
            c([self.m0, mm]), c([mm, self.m1]), c([self.r0, rm]), c([rm, self.r1]),
        )  # fmt: skip

    def select_pairs(self, ok: np.ndarray) -> _Intervals:
        return self.select(ok[self.e])


@dataclass
class CheckStats:
    """Counters of one validator (for reports and tuning)."""

    states: int = 0  # configurations evaluated
    calls: int = 0  # batched evaluations
    edges: int = 0
    edges_invalid: int = 0
    fallback_intervals: int = 0  # intervals accepted at the resolution, not certified


@dataclass
class FastValidity:
    """State validity and certified edge checks on a `SphereScene` (see the module docstring).

    States and edges are cached (a query checks the same tree and path states again and
    again): after any change of the scene call `clear_cache()`, and after attaching or
    detaching a part `refresh()` (it changes the reach bounds; it clears the caches too)."""

    scene: SphereScene
    d_min: float = DEFAULT_D_MIN
    resolution_m: float = DEFAULT_RESOLUTION_M
    coarse_m: float = DEFAULT_COARSE_M
    cut_factor: float = 0.8
    local_reach: bool = True
    cache_size: int = 200_000
    stats: CheckStats = field(default_factory=CheckStats)
    # a condition-number limit on every state and edge (`planning.condition_limit`), or None
    condition: ConditionLimit | None = None

    def __post_init__(self) -> None:
        robot = self.scene.own.robot
        self.lower = robot.params.lower.copy()
        self.upper = robot.params.upper.copy()
        g = robot.geometry
        pairs = g.self_pairs
        lower_link = g.link_index[pairs[:, 0]]
        if np.any(lower_link >= N_GROUPS):
            raise ValueError("a self pair whose lower link is beyond wrist 2: extend the groups")
        # self pairs go to the column of their lower link
        self._pi = np.ascontiguousarray(pairs[:, 0], dtype=np.int64)
        self._pj = np.ascontiguousarray(pairs[:, 1], dtype=np.int64)
        self._grp = np.ascontiguousarray(lower_link, dtype=np.int64)
        # the held part (rigid on the tool) against the arm's capsules but those of wrist 3 and
        # the tool, which hold it (as in `SphereScene`): a capsule on link c only moves
        # relative to the part through joints c+1..6, so its distance goes to column c
        hang = [g.links.index("wrist_3_link"), g.links.index("tool_link")]
        self._held_vs_caps = np.flatnonzero(~np.isin(g.link_index, hang)).astype(np.int64)
        self._held_grp = np.ascontiguousarray(g.link_index[self._held_vs_caps], dtype=np.int64)
        if np.any(self._held_grp >= N_GROUPS):
            raise ValueError("a held-part pair beyond wrist 2: extend the groups")
        self._dh = tuple(np.asarray(v, dtype=float) for v in (robot.params.d, robot.params.a,
                                                             robot.params.alpha))  # fmt: skip
        self._mask = (np.arange(6)[None, :] >= np.arange(N_GROUPS)[:, None]).astype(float)
        # the local bound's joint mask, all zeros when it is switched off
        self._mask_local = self._mask if self.local_reach else np.zeros_like(self._mask)
        self._no_held = np.zeros((0, 3))
        self._no_held_r = np.zeros(0)
        self.refresh()

    # -- distances ------------------------------------------------------------------------
    def refresh(self) -> None:
        """Recompute the reach bounds (after attach or detach; clears the caches)."""
        self.R = joint_reach_bounds(self.scene)
        self.W = group_weights(self.R)
        self.clear_cache()

    def distances(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(d_total (N,), G (N, N_GROUPS), r (N, 6)) for configurations Q.

        d_total is the scene's (`SphereScene.distances_batch`): it decides validity. G holds
        the same distances sorted into the certificate's columns: column 0 min(d_env,
        d_robot) and the base's self pairs, column a the self pairs whose lower link is a and
        the held part against link a's capsules (re-evaluated here with the scene's capsule
        and sphere placement in one compiled pass); the row minimum of G is d_total
        (tested). r holds the local reach: the farthest any point distal to joint j is from
        joint j's axis at that state (at most R_j)."""
        s = self.scene
        Q = np.ascontiguousarray(np.atleast_2d(np.asarray(Q, dtype=float)))
        n = len(Q)
        self.stats.states += n
        self.stats.calls += 1
        d = s.distances_batch(Q)
        out = np.full((N_GROUPS, n), np.inf)
        r = np.empty((n, 6))
        arm = s.own
        g = arm.robot.geometry
        held = arm.held_local if arm.held_local is not None else self._no_held
        held_r = arm.held_radii if arm.held_radii is not None else self._no_held_r
        certify_kernels.groups_and_reach(
            Q, arm.fk.T_world_base, self._dh[0], self._dh[1], self._dh[2],
            g.link_index, g.a_local, g.b_local, g.radii,
            g.spheres.link_index, g.spheres.centers_local, g.spheres.radii,
            np.ascontiguousarray(held, dtype=float), np.ascontiguousarray(held_r, dtype=float),
            self._pi, self._pj, self._grp, self._held_vs_caps, self._held_grp,
            out, r,
        )  # fmt: skip
        d0 = out[0]
        np.minimum(d0, d.d_env, out=d0)
        np.minimum(d0, d.d_robot, out=d0)
        if not self.local_reach:
            return d.d_total, out.T, np.broadcast_to(self.R, (n, 6))
        return d.d_total, out.T, np.minimum(r, self.R)

    def d_total(self, Q: np.ndarray) -> np.ndarray:
        return self.distances(Q)[0]

    def within_limits(self, Q: np.ndarray) -> np.ndarray:
        Q = np.atleast_2d(Q)
        return np.all((Q >= self.lower - 1e-9) & (Q <= self.upper + 1e-9), axis=1)

    def valid(self, Q: np.ndarray) -> np.ndarray:
        """(N,) bool: within the joint limits and d_total >= d_min in the fast scene (states
        are cached, see `clear_cache`)."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        ok = self.within_limits(Q) & (self._lookup(Q)[0] >= self.d_min)
        if self.condition is not None and ok.any():
            ok[ok] = self.condition.ok_states(Q[ok])
        return ok

    def is_valid(self, q: np.ndarray) -> bool:
        return bool(self.valid(q)[0])

    # -- caches -----------------------------------------------------------------------------
    def clear_cache(self) -> None:
        """Forget cached states and edges (call after any change of the scene)."""
        self._state_cache: dict[bytes, tuple[float, np.ndarray, np.ndarray]] = {}
        self._edge_cache: dict[bytes, bool] = {}

    def _lookup(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`distances` for rows of Q, from the state cache where possible; the missing rows
        are evaluated in one batch and cached."""
        n = len(Q)
        tot = np.empty(n)
        G = np.empty((n, N_GROUPS))
        r = np.empty((n, 6))
        keys = [q.tobytes() for q in Q]
        missing = []
        for i, k in enumerate(keys):
            hit = self._state_cache.get(k)
            if hit is None:
                missing.append(i)
            else:
                tot[i], G[i], r[i] = hit
        if missing:
            t_m, G_m, r_m = self.distances(Q[missing])
            tot[missing], G[missing], r[missing] = t_m, G_m, r_m
            if len(self._state_cache) > self.cache_size:
                self._state_cache.clear()
            for j, i in enumerate(missing):
                self._state_cache[keys[i]] = (float(t_m[j]), G_m[j].copy(), r_m[j].copy())
        return tot, G, r

    # -- edges ------------------------------------------------------------------------------
    def reach(self, m: np.ndarray, r: np.ndarray, adq: np.ndarray) -> np.ndarray:
        """(I, N_GROUPS): how far along an edge (in its parameter t, per unit of which the
        joints move by adq (I, 6)) an end state with margins m (I, G) and local reach r
        (I, 6) keeps every group clear of d_min.

        Two valid bounds on the displacement D(t) of any point, the larger reach wins: the
        global D <= t L with L = W |dq|, and the local one: a point's distance from joint
        j's axis changes by at most D itself, so D' <= rho + S D with rho = sum r_j |dq_j|
        and S = sum |dq_j| over the group's joints, hence D(t) <= rho (exp(S t) - 1) / S and
        the reach is log(1 + m S / rho) / S."""
        m = np.maximum(m, 0.0)
        L = adq @ self.W.T
        if not self.local_reach:
            with np.errstate(divide="ignore", invalid="ignore"):
                return np.where(L > 0.0, m / L, np.inf)
        rho = (r * adq) @ self._mask.T
        S = adq @ self._mask.T
        with np.errstate(divide="ignore", invalid="ignore"):
            t_glob = np.where(L > 0.0, m / L, np.inf)
            t_loc = np.where(
                rho > 0.0,
                np.where(S > 1e-12, np.log1p(m * S / rho) / np.maximum(S, 1e-12), m / rho),
                np.inf,
            )
        return np.maximum(t_glob, t_loc)

    def check_edge(self, qa: np.ndarray, qb: np.ndarray) -> bool:
        """One straight joint-space edge (both ends included), certified (module docstring);
        results and end states are cached until `clear_cache`."""
        key = qa.tobytes() + qb.tobytes()
        hit = self._edge_cache.get(key)
        if hit is not None:
            return hit
        ok = self._check_one(qa, qb)
        if ok and self.condition is not None:
            ok = bool(self.condition.ok_edges(qa, qb)[0])
        if len(self._edge_cache) > self.cache_size:
            self._edge_cache.clear()
        self._edge_cache[key] = ok
        self._edge_cache[qb.tobytes() + qa.tobytes()] = ok
        return ok

    def _check_one(self, qa: np.ndarray, qb: np.ndarray) -> bool:
        """`check_edges` for one edge with few numpy calls: most edges the planner and the
        simplifier ask about are certified by their two (usually cached) end states."""
        lo, hi = self.lower - 1e-9, self.upper + 1e-9
        if (qa < lo).any() or (qa > hi).any() or (qb < lo).any() or (qb > hi).any():
            return False
        self.stats.edges += 1
        ha, hb = self._state_cache.get(qa.tobytes()), self._state_cache.get(qb.tobytes())
        adq = np.abs(qb - qa)[None]
        c = np.empty(1)
        if ha is None or hb is None:
            tot, G, r = self._lookup(np.stack([qa, qb]))
            ha, hb = (tot[0], G[0], r[0]), (tot[1], G[1], r[1])
        if ha[0] < self.d_min or hb[0] < self.d_min:
            self.stats.edges_invalid += 1
            return False
        certify_kernels.cover(
            (ha[1] - self.d_min)[None], ha[2][None], (hb[1] - self.d_min)[None], hb[2][None],
            adq, self.W, self._mask_local, c,
        )  # fmt: skip
        if c[0] >= 1.0:
            return True
        n = self._n_cut(float(adq[0] @ self.R), float(c[0]))
        t = np.linspace(0.0, 1.0, n + 1)
        M = np.empty((n + 1, N_GROUPS))
        Rl = np.empty((n + 1, 6))
        M[0], Rl[0] = ha[1] - self.d_min, ha[2]
        M[-1], Rl[-1] = hb[1] - self.d_min, hb[2]
        if n > 1:
            tot, Gi, ri = self.distances(qa + t[1:-1, None] * (qb - qa))
            if (tot < self.d_min).any():
                self.stats.edges_invalid += 1
                return False
            M[1:-1], Rl[1:-1] = Gi - self.d_min, ri
        return self._refine_one(qa, qb, t, M, Rl, adq[0])

    def _n_cut(self, L0: float, span: float) -> int:
        """Number of intervals of the first cut (see `check_edges`)."""
        n = max(1.0 / max(self.cut_factor * span, 1e-9), L0 / self.coarse_m)
        return int(max(1.0, np.ceil(min(n, np.ceil(L0 / self.resolution_m)))))

    def _refine_one(self, qa, qb, t, M, Rl, adq: np.ndarray) -> bool:
        """Bisect the uncertified intervals of one edge's samples (t, margins M, local reach
        Rl) until all are certified or at the resolution; the bookkeeping in one compiled call
        per round."""
        dq = qb - qa
        L0 = float(adq @ self.R)
        while True:
            split = np.empty(len(t) - 1, dtype=np.bool_)
            self.stats.fallback_intervals += certify_kernels.adjacent_splits(
                t, M, Rl, adq, self.W, self._mask_local, L0, self.resolution_m, split
            )
            idx = np.flatnonzero(split)
            if len(idx) == 0:
                return True
            tm = 0.5 * (t[idx] + t[idx + 1])
            tot, Gm, rm = self.distances(qa + tm[:, None] * dq)
            if (tot < self.d_min).any():
                self.stats.edges_invalid += 1
                return False
            t = np.insert(t, idx + 1, tm)
            M = np.insert(M, idx + 1, Gm - self.d_min, axis=0)
            Rl = np.insert(Rl, idx + 1, rm, axis=0)

    def check_edges(
        self, QA: np.ndarray, QB: np.ndarray, stop_at_first: bool = False
    ) -> np.ndarray:
        """(E,) bool: each straight joint-space edge QA[e] -> QB[e] certified valid (both ends
        included). Batched over all edges: the end states (from the cache where possible),
        then one batch for the first cut, then one batch per bisection round."""
        QA = np.atleast_2d(np.asarray(QA, dtype=float))
        QB = np.atleast_2d(np.asarray(QB, dtype=float))
        n_e = len(QA)
        self.stats.edges += n_e
        ok = self.within_limits(QA) & self.within_limits(QB)
        if not ok.any():
            self.stats.edges_invalid += n_e
            return ok
        tot_e, G_e, r_e = self._lookup(np.concatenate([QA, QB]))
        ok &= (tot_e[:n_e] >= self.d_min) & (tot_e[n_e:] >= self.d_min)
        if stop_at_first and not ok.all():
            self.stats.edges_invalid += int((~ok).sum())
            return ok
        dq = QB - QA
        adq = np.abs(dq)
        L0 = adq @ self.R  # all-joints displacement bound of each edge (m)
        MA, MB = G_e[:n_e] - self.d_min, G_e[n_e:] - self.d_min
        rA, rB = r_e[:n_e], r_e[n_e:]
        span = np.empty(n_e)
        certify_kernels.cover(MA, rA, MB, rB, adq, self.W, self._mask_local, span)
        # edges certified by their two end states alone need no further state
        done = ~ok | (span >= 1.0)
        todo = np.flatnonzero(~done)
        if len(todo):
            # first cut: as fine as the end states' reach suggests (`cut_factor` of it), at
            # most `coarse_m` of displacement, at least `resolution_m`
            span = self.cut_factor * span[todo]
            n_cut = np.ceil(np.maximum(1.0 / np.maximum(span, 1e-9), L0[todo] / self.coarse_m))
            n_cut = np.minimum(n_cut, np.ceil(L0[todo] / self.resolution_m))
            n_cut = np.clip(n_cut, 1, None).astype(int)
            reps = n_cut + 1
            edges = np.repeat(todo, reps)
            starts = np.cumsum(reps) - reps
            k = np.arange(len(edges)) - np.repeat(starts, reps)
            nk = np.repeat(n_cut, reps)
            t = k / nk
            inner = (k > 0) & (k < nk)
            first, last = k == 0, k == nk
            M = np.empty((len(edges), N_GROUPS))
            Rl = np.empty((len(edges), 6))
            M[first], Rl[first] = MA[edges[first]], rA[edges[first]]
            M[last], Rl[last] = MB[edges[last]], rB[edges[last]]
            if inner.any():
                e_in = edges[inner]
                tot, Gi, ri = self.distances(QA[e_in] + t[inner, None] * dq[e_in])
                M[inner], Rl[inner] = Gi - self.d_min, ri
                bad = tot < self.d_min
                if bad.any():
                    ok[np.unique(e_in[bad])] = False
            same = edges[1:] == edges[:-1]
            iv = _Intervals(
                edges[:-1][same], t[:-1][same], t[1:][same],
                M[:-1][same], M[1:][same], Rl[:-1][same], Rl[1:][same],
            )  # fmt: skip
            iv = iv.select(ok[iv.e])
            while len(iv.e):
                if stop_at_first and not ok.all():
                    break
                h = iv.t1 - iv.t0
                c = np.empty(len(h))
                certify_kernels.cover(
                    iv.m0, iv.r0, iv.m1, iv.r1, np.ascontiguousarray(adq[iv.e]), self.W,
                    self._mask_local, c,
                )  # fmt: skip
                cert = c >= h
                fine = h * L0[iv.e] <= self.resolution_m
                self.stats.fallback_intervals += int((~cert & fine).sum())
                split = ~cert & ~fine
                if not split.any():
                    break
                iv = iv.select(split)
                tm = 0.5 * (iv.t0 + iv.t1)
                tot, Gm, rm = self.distances(QA[iv.e] + tm[:, None] * dq[iv.e])
                bad = tot < self.d_min
                if bad.any():
                    ok[np.unique(iv.e[bad])] = False
                iv = iv.split(tm, Gm - self.d_min, rm).select_pairs(ok)
        if self.condition is not None and ok.any():
            ok[ok] = self.condition.ok_edges(QA[ok], QB[ok])
        self.stats.edges_invalid += int((~ok).sum())
        return ok

    def check_path(self, path: np.ndarray) -> tuple[bool, int]:
        """(valid, index of the first invalid segment or -1) for waypoints (n, 6)."""
        path = np.atleast_2d(np.asarray(path, dtype=float))
        if len(path) == 1:
            return bool(self.valid(path)[0]), (-1 if self.valid(path)[0] else 0)
        ok = self.check_edges(path[:-1], path[1:])
        bad = np.flatnonzero(~ok)
        return (not len(bad)), (int(bad[0]) if len(bad) else -1)

    # -- geometry of motion -------------------------------------------------------------------
    def displacement_bound(self, qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
        """B(qb - qa): the most any point of the arm moves along the straight edge(s) (m)."""
        return np.abs(np.atleast_2d(qb) - np.atleast_2d(qa)) @ self.R
