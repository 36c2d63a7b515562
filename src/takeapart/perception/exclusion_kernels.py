"""The self filter's distances, compiled (numba): for each point, the least signed distance
to the bodies that a bounding-sphere test puts within a cutoff of it (+inf where none is).

The same arithmetic as `ExcludedBodies.body_distance` (capsule: the clamped projection onto
the segment; sphere; oriented box: the outside distance plus the inside depth), one point
at a time, instead of one numpy pass per body (45 bodies in the default cell: the filter's
per-body loops took 8 ms of a 320x240 frame). Values agree with numpy's to rounding
(tests/perception/test_exclusion_kernels.py); the map's decisions (a point within the
padding, a voxel wholly inside) are the same on every recorded frame
(tests/runtime/test_exactness.py).
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, inline="always")
def _distance(j, px, py, pz, cap_a, ab, ab2, cap_r, sph_c, sph_r, box_T, box_h):
    """Signed distance from (px, py, pz) to body j (capsules, then spheres, then boxes)."""
    nc = cap_r.shape[0]
    ns = sph_r.shape[0]
    if j < nc:
        ax = px - cap_a[j, 0]
        ay = py - cap_a[j, 1]
        az = pz - cap_a[j, 2]
        t = 0.0
        if ab2[j] > 0:
            t = (ax * ab[j, 0] + ay * ab[j, 1] + az * ab[j, 2]) / ab2[j]
            t = min(max(t, 0.0), 1.0)
        ax -= t * ab[j, 0]
        ay -= t * ab[j, 1]
        az -= t * ab[j, 2]
        return np.sqrt(ax * ax + ay * ay + az * az) - cap_r[j]
    if j < nc + ns:
        m = j - nc
        ax = px - sph_c[m, 0]
        ay = py - sph_c[m, 1]
        az = pz - sph_c[m, 2]
        return np.sqrt(ax * ax + ay * ay + az * az) - sph_r[m]
    m = j - nc - ns
    rx = px - box_T[m, 0, 3]
    ry = py - box_T[m, 1, 3]
    rz = pz - box_T[m, 2, 3]
    out2 = 0.0
    qmax = -np.inf
    for k in range(3):
        q = abs(rx * box_T[m, 0, k] + ry * box_T[m, 1, k] + rz * box_T[m, 2, k]) - box_h[m, k]
        qmax = max(qmax, q)
        if q > 0.0:
            out2 += q * q
    return np.sqrt(out2) + min(qmax, 0.0)


@nb.njit(cache=True)
def min_distance_near(
    points, cap_a, cap_b, cap_r, sph_c, sph_r, box_T, box_h, bound_c, bound_r, cutoff
):  # pragma: no cover - compiled
    """(N,) least signed distance from each of `points` (N,3) to the bodies whose bounding
    sphere (`bound_c`, `bound_r`: capsules, then spheres, then boxes) comes within `cutoff`
    of it; +inf where none does. Points sorted by x (as voxel keys are) are visited body by
    body, each body only in the x slab it can reach."""
    n = points.shape[0]
    nc = cap_r.shape[0]
    n_bodies = nc + sph_r.shape[0] + box_h.shape[0]
    out = np.full(n, np.inf)
    reach = np.empty(n_bodies)
    for j in range(n_bodies):
        reach[j] = bound_r[j] + cutoff + 1e-9  # a hair of slack: never prune on a rounding tie
    ab = np.empty((nc, 3))
    ab2 = np.empty(nc)
    for j in range(nc):
        s = 0.0
        for k in range(3):
            ab[j, k] = cap_b[j, k] - cap_a[j, k]
            s += ab[j, k] * ab[j, k]
        ab2[j] = s
    x_sorted = True
    for i in range(1, n):
        if points[i, 0] < points[i - 1, 0]:
            x_sorted = False
            break
    if x_sorted:  # body by body, each only in the x slab it can reach
        x = points[:, 0].copy()
        for j in range(n_bodies):
            i0 = np.searchsorted(x, bound_c[j, 0] - reach[j], side="left")
            i1 = np.searchsorted(x, bound_c[j, 0] + reach[j], side="right")
            r2 = reach[j] * reach[j]
            for i in range(i0, i1):
                px, py, pz = points[i, 0], points[i, 1], points[i, 2]
                dx, dy, dz = px - bound_c[j, 0], py - bound_c[j, 1], pz - bound_c[j, 2]
                if dx * dx + dy * dy + dz * dz > r2:
                    continue
                d = _distance(j, px, py, pz, cap_a, ab, ab2, cap_r, sph_c, sph_r, box_T, box_h)
                if d < out[i]:
                    out[i] = d
        return out
    for i in range(n):  # point by point (sorting them costs more than it saves)
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        best = np.inf
        for j in range(n_bodies):
            dx, dy, dz = px - bound_c[j, 0], py - bound_c[j, 1], pz - bound_c[j, 2]
            if dx * dx + dy * dy + dz * dz > reach[j] * reach[j]:
                continue
            d = _distance(j, px, py, pz, cap_a, ab, ab2, cap_r, sph_c, sph_r, box_T, box_h)
            if d < best:
                best = d
        out[i] = best
    return out


def least_distance_near(bodies, points: np.ndarray, cutoff: float) -> np.ndarray:
    """`min_distance_near` for an `ExcludedBodies`."""
    p = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
    if p.shape[0] == 0 or bodies.n_bodies == 0:
        return np.full(p.shape[0], np.inf)
    c, r = bodies.bounding_spheres()
    return min_distance_near(
        p,
        bodies.capsule_a,
        bodies.capsule_b,
        bodies.capsule_radius,
        bodies.sphere_center,
        bodies.sphere_radius,
        np.ascontiguousarray(bodies.box_T_world_box),
        bodies.box_half_extents,
        np.ascontiguousarray(c),
        np.ascontiguousarray(r),
        float(cutoff),
    )
