"""Compiled helpers of the edge certificate (`takeapart.planning.validity`), numba.

The certificate needs the arm's self distances per group of link pairs (a pair's distance can
only change through the joints between its links), which the fast scene reports only as one
minimum, and each state's local reach (how far the arm sticks out from each joint axis).
`groups_and_reach` computes both for all configurations in one pass (FK, capsule and sphere
placement as `takeapart.planning.kernels.arm_geometry` does), and `cover` / `adjacent_splits` do
the certificate's interval arithmetic, so a check costs one scene query plus two compiled calls
instead of a few dozen numpy operations. The closed-form segment distance is Ericson's
("Real-Time Collision Detection", 5.1.9), as in `takeapart.planning.segments`; the tests check
the group minimum against the scene's own d_total.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from takeapart.planning import kernels

_EPS = 1e-12
_JIT = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}


# the closed-form distances and the DH chain are the fast scene's own kernels
seg_seg = kernels._seg_seg
_pt_seg = kernels._pt_seg


@nb.njit(**_JIT)
def _reach(m, r, adq, W, mask, g) -> float:
    """Edge-parameter reach of one end state for group g (see `FastValidity.reach`)."""
    if m <= 0.0:
        return 0.0
    L = 0.0
    rho = 0.0
    S = 0.0
    for j in range(6):
        L += W[g, j] * adq[j]
        rho += mask[g, j] * r[j] * adq[j]
        S += mask[g, j] * adq[j]
    if L <= 0.0:
        return math.inf
    best = m / L
    if rho > 0.0:
        if S > 1e-12:
            loc = math.log1p(m * S / rho) / S
        else:
            loc = m / rho
        if loc > best:
            best = loc
    return best


@nb.njit(**_JIT)
def cover(m0, r0, m1, r1, adq, W, mask, out):
    """out[i] = min over groups of reach(end 0) + reach(end 1) for interval i: the interval
    (of edge-parameter length h) is certified when out[i] >= h. m0, m1 (I, G) margins,
    r0, r1 (I, 6) local reach, adq (I, 6) |dq| of the interval's edge."""
    n_g = m0.shape[1]
    for i in range(m0.shape[0]):
        best = math.inf
        for g in range(n_g):
            c = _reach(m0[i, g], r0[i], adq[i], W, mask, g) + _reach(
                m1[i, g], r1[i], adq[i], W, mask, g
            )
            if c < best:
                best = c
        out[i] = best


@nb.njit(**_JIT)
def adjacent_splits(t, M, Rl, adq, W, mask, L0, resolution, split):
    """For samples of one edge sorted by t (margins M (K, G), local reach Rl (K, 6)): mark in
    `split` (K - 1,) the intervals that are neither certified nor below the resolution;
    return the number of intervals accepted at the resolution (not certified)."""
    fallback = 0
    for i in range(t.shape[0] - 1):
        h = t[i + 1] - t[i]
        best = math.inf
        for g in range(M.shape[1]):
            c = _reach(M[i, g], Rl[i], adq, W, mask, g) + _reach(
                M[i + 1, g], Rl[i + 1], adq, W, mask, g
            )
            if c < best:
                best = c
        if best >= h:
            split[i] = False
        elif h * L0 <= resolution:
            split[i] = False
            fallback += 1
        else:
            split[i] = True
    return fallback


_fk = kernels.fk_one


@nb.njit(**_JIT)
def _place(P, local, out):
    for r in range(3):
        out[r] = P[r, 0] * local[0] + P[r, 1] * local[1] + P[r, 2] * local[2] + P[r, 3]


@nb.njit(**_JIT)
def groups_and_reach(
    Q, T_base, d, a, alpha,
    cap_link, a_local, b_local, cap_r,
    sph_link, s_local, s_rad,
    held_local, held_rad,
    pi, pj, grp, held_caps, held_grp,
    out_g, out_r,
):  # fmt: skip
    """One pass per state: FK, the self pairs' and the held part's distances per certificate
    group (min into out_g (G, N), pre-filled with inf) and the local reach out_r (N, 6)
    (`axis_radii`). The same arithmetic as `self_groups_min`, `held_groups_min` and
    `axis_radii` on the scene's placement, without the intermediate arrays."""
    n_c = cap_link.shape[0]
    n_s = sph_link.shape[0]
    n_h = held_local.shape[0]
    poses = np.empty((8, 4, 4))
    T = np.empty((4, 4))
    tmp = np.empty((4, 4))
    A = np.empty((n_c, 3))
    B = np.empty((n_c, 3))
    S = np.empty((n_s + n_h, 3))
    S_link = np.empty(n_s + n_h, np.int64)
    S_rad = np.empty(n_s + n_h)
    for m in range(n_s):
        S_link[m] = sph_link[m]
        S_rad[m] = s_rad[m]
    for h in range(n_h):
        S_link[n_s + h] = 7
        S_rad[n_s + h] = held_rad[h]
    for k in range(Q.shape[0]):
        _fk(Q[k], T_base, d, a, alpha, poses, T, tmp)
        for j in range(n_c):
            _place(poses[cap_link[j]], a_local[j], A[j])
            _place(poses[cap_link[j]], b_local[j], B[j])
        for m in range(n_s):
            _place(poses[sph_link[m]], s_local[m], S[m])
        for h in range(n_h):
            _place(poses[7], held_local[h], S[n_s + h])
        for m in range(pi.shape[0]):
            i = pi[m]
            j = pj[m]
            dd = seg_seg(A[i, 0], A[i, 1], A[i, 2], B[i, 0], B[i, 1], B[i, 2],
                         A[j, 0], A[j, 1], A[j, 2], B[j, 0], B[j, 1], B[j, 2])  # fmt: skip
            dd = dd - cap_r[i] - cap_r[j]
            g = grp[m]
            if dd < out_g[g, k]:
                out_g[g, k] = dd
        for m in range(held_caps.shape[0]):
            j = held_caps[m]
            g = held_grp[m]
            best = out_g[g, k]
            for h in range(n_h):
                s = n_s + h
                dd = _pt_seg(S[s, 0], S[s, 1], S[s, 2], A[j, 0], A[j, 1], A[j, 2],
                             B[j, 0], B[j, 1], B[j, 2])  # fmt: skip
                dd = dd - held_rad[h] - cap_r[j]
                if dd < best:
                    best = dd
            out_g[g, k] = best
        for jj in range(1, 7):
            P = poses[jj]
            ox, oy, oz = P[0, 3], P[1, 3], P[2, 3]
            zx, zy, zz = P[0, 2], P[1, 2], P[2, 2]
            best = 0.0
            for m in range(n_s + n_h):
                if S_link[m] < jj:
                    continue
                px = S[m, 0] - ox
                py = S[m, 1] - oy
                pz = S[m, 2] - oz
                t = px * zx + py * zy + pz * zz
                qx, qy, qz = px - t * zx, py - t * zy, pz - t * zz
                dist = math.sqrt(qx * qx + qy * qy + qz * qz) + S_rad[m]
                if dist > best:
                    best = dist
            out_r[k, jj - 1] = best
