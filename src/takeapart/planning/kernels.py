"""Compiled inner loops of the fast scene (numba): FK, capsule and sphere placement, and the
min-distance reductions.

numpy pays about a microsecond per array operation, which dominates a single-state query (a
monitor cycle) and, through many temporaries, a batched one (a planner's edge check). These
kernels do the same arithmetic as `takeapart.robots.batch_fk`, `takeapart.planning.segments`
and `takeapart.perception.distance_field.DistanceField.distance` in one pass without
temporaries, and are tested against those numpy versions. `cache=True` keeps the compiled
code between processes (first use in a fresh checkout compiles for a few seconds).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_EPS = 1e-12
_JIT = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}


@nb.njit(**_JIT)
def fk_one(q, T_base, d, a, alpha, poses, T, tmp):
    """The 8 link poses (base, six links, flange) of one configuration into `poses` (8,4,4):
    link i+1 = DH frame i turned by joint i+1 (as `BatchFK`). T, tmp: (4,4) work arrays."""
    T[:, :] = T_base
    poses[0] = T_base
    for i in range(6):
        c = math.cos(q[i])
        s = math.sin(q[i])
        # T <- T @ Rz(q_i)
        for r in range(4):
            x0 = T[r, 0]
            x1 = T[r, 1]
            T[r, 0] = x0 * c + x1 * s
            T[r, 1] = -x0 * s + x1 * c
        poses[i + 1] = T
        # T <- T @ Tz(d) Tx(a) Rx(alpha)
        ca = math.cos(alpha[i])
        sa = math.sin(alpha[i])
        for r in range(4):
            x0 = T[r, 0]
            x1 = T[r, 1]
            x2 = T[r, 2]
            x3 = T[r, 3]
            tmp[r, 0] = x0
            tmp[r, 1] = x1 * ca + x2 * sa
            tmp[r, 2] = -x1 * sa + x2 * ca
            tmp[r, 3] = x0 * a[i] + x2 * d[i] + x3
        T[:, :] = tmp
    poses[7] = T


@nb.njit(**_JIT)
def arm_geometry(
    Q,
    T_base,
    d,
    a,
    alpha,
    link_of_cap,
    a_local,
    b_local,
    link_of_sph,
    s_local,
    held_local,
    caps_a,
    caps_b,
    sph,
    held,
):
    """World capsule end points (N,C,3) x2, arm spheres (N,S,3) and held-part spheres (N,H,3)
    for configurations Q (N,6): the DH chain of `BatchFK` (link i+1 = DH frame i turned by
    joint i+1; link 7 = flange)."""
    n = Q.shape[0]
    poses = np.empty((8, 4, 4))
    T = np.empty((4, 4))
    tmp = np.empty((4, 4))
    for k in range(n):
        fk_one(Q[k], T_base, d, a, alpha, poses, T, tmp)
        for j in range(link_of_cap.shape[0]):
            P = poses[link_of_cap[j]]
            for r in range(3):
                caps_a[k, j, r] = (
                    P[r, 0] * a_local[j, 0]
                    + P[r, 1] * a_local[j, 1]
                    + P[r, 2] * a_local[j, 2]
                    + P[r, 3]
                )
                caps_b[k, j, r] = (
                    P[r, 0] * b_local[j, 0]
                    + P[r, 1] * b_local[j, 1]
                    + P[r, 2] * b_local[j, 2]
                    + P[r, 3]
                )
        for j in range(link_of_sph.shape[0]):
            P = poses[link_of_sph[j]]
            for r in range(3):
                sph[k, j, r] = (
                    P[r, 0] * s_local[j, 0]
                    + P[r, 1] * s_local[j, 1]
                    + P[r, 2] * s_local[j, 2]
                    + P[r, 3]
                )
        P = poses[7]
        for j in range(held_local.shape[0]):
            for r in range(3):
                held[k, j, r] = (
                    P[r, 0] * held_local[j, 0]
                    + P[r, 1] * held_local[j, 1]
                    + P[r, 2] * held_local[j, 2]
                    + P[r, 3]
                )


@nb.njit(**_JIT)
def _seg_seg(p1x, p1y, p1z, q1x, q1y, q1z, p2x, p2y, p2z, q2x, q2y, q2z):
    d1x, d1y, d1z = q1x - p1x, q1y - p1y, q1z - p1z
    d2x, d2y, d2z = q2x - p2x, q2y - p2y, q2z - p2z
    rx, ry, rz = p1x - p2x, p1y - p2y, p1z - p2z
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    if a <= _EPS and e <= _EPS:
        s = 0.0
        t = 0.0
    elif a <= _EPS:
        s = 0.0
        t = min(max(f / e, 0.0), 1.0)
    else:
        c = d1x * rx + d1y * ry + d1z * rz
        if e <= _EPS:
            t = 0.0
            s = min(max(-c / a, 0.0), 1.0)
        else:
            b = d1x * d2x + d1y * d2y + d1z * d2z
            denom = a * e - b * b
            s = 0.0
            if denom > _EPS * max(a * e, _EPS):
                s = min(max((b * f - c * e) / denom, 0.0), 1.0)
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = min(max(-c / a, 0.0), 1.0)
            elif t > 1.0:
                t = 1.0
                s = min(max((b - c) / a, 0.0), 1.0)
    dx = p1x + s * d1x - (p2x + t * d2x)
    dy = p1y + s * d1y - (p2y + t * d2y)
    dz = p1z + s * d1z - (p2z + t * d2z)
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@nb.njit(**_JIT)
def _pt_seg(px, py, pz, ax, ay, az, bx, by, bz):
    abx, aby, abz = bx - ax, by - ay, bz - az
    den = abx * abx + aby * aby + abz * abz
    t = 0.0
    if den > _EPS:
        t = min(max(((px - ax) * abx + (py - ay) * aby + (pz - az) * abz) / den, 0.0), 1.0)
    dx = px - (ax + t * abx)
    dy = py - (ay + t * aby)
    dz = pz - (az + t * abz)
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@nb.njit(**_JIT)
def capsules_min(A1, B1, R1, A2, B2, R2, out):
    """out[k] = min(out[k], min over pairs (segment distance - r1 - r2)); A2 may have batch 1."""
    n = A1.shape[0]
    one = A2.shape[0] == 1
    for k in range(n):
        k2 = 0 if one else k
        best = out[k]
        for i in range(A1.shape[1]):
            for j in range(A2.shape[1]):
                dd = (
                    _seg_seg(
                        A1[k, i, 0],
                        A1[k, i, 1],
                        A1[k, i, 2],
                        B1[k, i, 0],
                        B1[k, i, 1],
                        B1[k, i, 2],
                        A2[k2, j, 0],
                        A2[k2, j, 1],
                        A2[k2, j, 2],
                        B2[k2, j, 0],
                        B2[k2, j, 1],
                        B2[k2, j, 2],
                    )
                    - R1[i]
                    - R2[j]
                )
                if dd < best:
                    best = dd
        out[k] = best


@nb.njit(**_JIT)
def capsule_pairs_min(A, B, R, pi, pj, out):
    """Self distance: out[k] = min over listed capsule pairs (pi[m], pj[m])."""
    for k in range(A.shape[0]):
        best = out[k]
        for m in range(pi.shape[0]):
            i = pi[m]
            j = pj[m]
            dd = _seg_seg(
                A[k, i, 0],
                A[k, i, 1],
                A[k, i, 2],
                B[k, i, 0],
                B[k, i, 1],
                B[k, i, 2],
                A[k, j, 0],
                A[k, j, 1],
                A[k, j, 2],
                B[k, j, 0],
                B[k, j, 1],
                B[k, j, 2],
            )
            dd -= R[i] + R[j]
            if dd < best:
                best = dd
        out[k] = best


@nb.njit(**_JIT)
def spheres_capsules_min(S, SR, A, B, R, caps, out):
    """out[k] = min over spheres and the capsules listed in `caps` (point-segment - radii);
    S or A may have batch 1."""
    n = max(S.shape[0], A.shape[0])
    for k in range(n):
        ks = 0 if S.shape[0] == 1 else k
        ka = 0 if A.shape[0] == 1 else k
        best = out[k]
        for i in range(S.shape[1]):
            for m in range(caps.shape[0]):
                j = caps[m]
                dd = (
                    _pt_seg(
                        S[ks, i, 0],
                        S[ks, i, 1],
                        S[ks, i, 2],
                        A[ka, j, 0],
                        A[ka, j, 1],
                        A[ka, j, 2],
                        B[ka, j, 0],
                        B[ka, j, 1],
                        B[ka, j, 2],
                    )
                    - SR[i]
                    - R[j]
                )
                if dd < best:
                    best = dd
        out[k] = best


@nb.njit(**_JIT)
def spheres_spheres_min(S1, R1, S2, R2, out):
    for k in range(S1.shape[0]):
        k2 = 0 if S2.shape[0] == 1 else k
        best = out[k]
        for i in range(S1.shape[1]):
            for j in range(S2.shape[1]):
                dx = S1[k, i, 0] - S2[k2, j, 0]
                dy = S1[k, i, 1] - S2[k2, j, 1]
                dz = S1[k, i, 2] - S2[k2, j, 2]
                dd = math.sqrt(dx * dx + dy * dy + dz * dz) - R1[i] - R2[j]
                if dd < best:
                    best = dd
        out[k] = best


@nb.njit(**_JIT)
def field_distance(px, py, pz, values, lo, inv_c, cell, shape, contained):
    """`DistanceField.distance` for one point: the Lipschitz lower envelope of the eight
    corner values (values in cell units); outside the grid the projection bound
    (`contained`: every obstacle inside the grid) or minus the distance to the grid."""
    u = (px * inv_c) - lo[0]
    v = (py * inv_c) - lo[1]
    w = (pz * inv_c) - lo[2]
    uc = min(max(u, 0.0), shape[0] - 1.0)
    vc = min(max(v, 0.0), shape[1] - 1.0)
    wc = min(max(w, 0.0), shape[2] - 1.0)
    i0 = min(int(uc), shape[0] - 2)
    j0 = min(int(vc), shape[1] - 2)
    k0 = min(int(wc), shape[2] - 2)
    fu = uc - i0
    fv = vc - j0
    fw = wc - k0
    best = -1e300
    for di in range(2):
        du = fu - di
        for dj in range(2):
            dv = fv - dj
            for dk in range(2):
                dw = fw - dk
                val = values[i0 + di, j0 + dj, k0 + dk] - math.sqrt(du * du + dv * dv + dw * dw)
                if val > best:
                    best = val
    ou = u - uc
    ov = v - vc
    ow = w - wc
    out2 = ou * ou + ov * ov + ow * ow
    if out2 == 0.0:
        return best * cell
    if contained:
        b = max(best, 0.0)
        return math.sqrt(b * b + out2) * cell
    return (best - math.sqrt(out2)) * cell


@nb.njit(**_JIT)
def spheres_boxes_min(S, SR, skip_mount, box_R, box_c, box_h, box_mount, out):
    """out[k] = min(out[k], min over spheres and boxes of (signed box distance - radius)).
    Boxes flagged `box_mount` are skipped for spheres flagged `skip_mount`."""
    nb_ = box_c.shape[0]
    for k in range(S.shape[0]):
        best = out[k]
        for i in range(S.shape[1]):
            x = S[k, i, 0]
            y = S[k, i, 1]
            z = S[k, i, 2]
            for b in range(nb_):
                if skip_mount[i] and box_mount[b]:
                    continue
                dx = x - box_c[b, 0]
                dy = y - box_c[b, 1]
                dz = z - box_c[b, 2]
                Rb = box_R[b]
                lx = abs(Rb[0, 0] * dx + Rb[1, 0] * dy + Rb[2, 0] * dz) - box_h[b, 0]
                ly = abs(Rb[0, 1] * dx + Rb[1, 1] * dy + Rb[2, 1] * dz) - box_h[b, 1]
                lz = abs(Rb[0, 2] * dx + Rb[1, 2] * dy + Rb[2, 2] * dz) - box_h[b, 2]
                ox = max(lx, 0.0)
                oy = max(ly, 0.0)
                oz = max(lz, 0.0)
                dd = math.sqrt(ox * ox + oy * oy + oz * oz) + min(max(lx, max(ly, lz)), 0.0)
                dd -= SR[i]
                if dd < best:
                    best = dd
        out[k] = best


@nb.njit(**_JIT)
def spheres_field_min(
    S, SR, values, lo, inv_c, cell, shape, contained, allow_lo, allow_hi, use_allow, out
):
    """out[k] = min(out[k], min over spheres of (field distance - radius)), skipping spheres
    whose centre lies in the allowed box [allow_lo, allow_hi] (the target's approach volume,
    where the tool may meet the part it is about to take)."""
    for k in range(S.shape[0]):
        best = out[k]
        for i in range(S.shape[1]):
            x = S[k, i, 0]
            y = S[k, i, 1]
            z = S[k, i, 2]
            if use_allow and (
                allow_lo[0] <= x <= allow_hi[0]
                and allow_lo[1] <= y <= allow_hi[1]
                and allow_lo[2] <= z <= allow_hi[2]
            ):
                continue
            dd = field_distance(x, y, z, values, lo, inv_c, cell, shape, contained) - SR[i]
            if dd < best:
                best = dd
        out[k] = best
