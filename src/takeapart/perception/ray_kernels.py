"""Clear-only rays against the occupied voxels, compiled (numba).

A clear-only ray (no return, the far part of a long ray, the ray to a robot's model cell or
to a voxel outside the bounds) can only change the map where it crosses a voxel that is
occupied now: every other voxel it crosses is free or unknown before and free after, and
with the map's sensor model a free and an unknown voxel read the same (not occupied) and
turn occupied alike at their next hit. So instead of casting every such ray through the
octree (thousands of 3 m rays a frame: 130 ms at 320x240), the rays are walked here, each
clipped to the box around the occupied voxels, and only the occupied voxels they cross are
updated in the tree.

The walk is OctoMap's own `computeRayKeys` (Amanatides-Woo voxel traversal on the same
keys, floor(x / resolution)): the origin's voxel and every voxel up to, not including, the
end voxel. The tests check it against pyoctomap's insertion.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True)
def crossed_voxels(origin, ends, occ_keys, resolution):  # pragma: no cover - compiled
    """Which of the voxels `occ_keys` (K,3 integer keys) the rays origin -> ends[i] cross
    (the end voxel excluded, as OctoMap). Returns a (K,) bool array."""
    K = occ_keys.shape[0]
    crossed = np.zeros(K, dtype=np.bool_)
    if K == 0:
        return crossed
    lo = occ_keys[0].copy()
    hi = occ_keys[0].copy()
    for k in range(K):
        for i in range(3):
            lo[i] = min(lo[i], occ_keys[k, i])
            hi[i] = max(hi[i], occ_keys[k, i])
    dims = hi - lo + 1
    grid = np.full(dims[0] * dims[1] * dims[2], -1, dtype=np.int64)
    for k in range(K):
        g = ((occ_keys[k, 0] - lo[0]) * dims[1] + occ_keys[k, 1] - lo[1]) * dims[2]
        grid[g + occ_keys[k, 2] - lo[2]] = k
    inv = 1.0 / resolution
    box_lo = np.empty(3)
    box_hi = np.empty(3)
    for i in range(3):
        box_lo[i] = lo[i] * resolution
        box_hi[i] = (hi[i] + 1) * resolution
    key = np.empty(3, dtype=np.int64)
    key_end = np.empty(3, dtype=np.int64)
    step = np.empty(3, dtype=np.int64)
    t_max = np.empty(3)
    t_delta = np.empty(3)
    d = np.empty(3)
    for r in range(ends.shape[0]):
        length = 0.0
        for i in range(3):
            d[i] = ends[r, i] - origin[i]
            length += d[i] * d[i]
        length = np.sqrt(length)
        if length <= 0.0:
            continue
        for i in range(3):
            d[i] /= length
            key_end[i] = np.int64(np.floor(ends[r, i] * inv))
        # the part of the ray inside the box (slabs)
        t_in, t_out = 0.0, length
        for i in range(3):
            if abs(d[i]) < 1e-15:
                if origin[i] < box_lo[i] or origin[i] > box_hi[i]:
                    t_in, t_out = 1.0, 0.0
            else:
                a = (box_lo[i] - origin[i]) / d[i]
                b = (box_hi[i] - origin[i]) / d[i]
                if a > b:
                    a, b = b, a
                t_in = max(t_in, a)
                t_out = min(t_out, b)
        if t_in > t_out:
            continue
        if t_in > 0.0:
            for i in range(3):
                key[i] = np.int64(np.floor((origin[i] + d[i] * t_in) * inv))
                # the entry point may sit on the box face: the voxel just inside
                key[i] = min(max(key[i], lo[i]), hi[i])
        else:
            for i in range(3):
                key[i] = np.int64(np.floor(origin[i] * inv))
        if key[0] == key_end[0] and key[1] == key_end[1] and key[2] == key_end[2]:
            continue
        for i in range(3):
            if d[i] > 0.0:
                step[i] = 1
            elif d[i] < 0.0:
                step[i] = -1
            else:
                step[i] = 0
            if step[i] != 0:
                border = (key[i] + 0.5) * resolution + step[i] * 0.5 * resolution
                t_max[i] = (border - origin[i]) / d[i]
                t_delta[i] = resolution / abs(d[i])
            else:
                t_max[i] = np.inf
                t_delta[i] = np.inf
        while True:
            inside = True
            for i in range(3):
                if key[i] < lo[i] or key[i] > hi[i]:
                    inside = False
            if inside:
                g = ((key[0] - lo[0]) * dims[1] + key[1] - lo[1]) * dims[2] + key[2] - lo[2]
                if grid[g] >= 0:
                    crossed[grid[g]] = True
            dim = 0
            if t_max[1] < t_max[dim]:
                dim = 1
            if t_max[2] < t_max[dim]:
                dim = 2
            key[dim] += step[dim]
            t_max[dim] += t_delta[dim]
            if key[0] == key_end[0] and key[1] == key_end[1] and key[2] == key_end[2]:
                break
            if min(t_max[0], min(t_max[1], t_max[2])) > length:
                break
            # left the box for good: nothing more to cross
            if (step[dim] > 0 and key[dim] > hi[dim]) or (step[dim] < 0 and key[dim] < lo[dim]):
                break
    return crossed


def clear_ray_ends(origin: np.ndarray, targets: np.ndarray, lengths_m: np.ndarray) -> np.ndarray:
    """The end points of clear-only rays of the given lengths towards `targets`."""
    dirs = targets - origin
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    return np.ascontiguousarray(origin + dirs * lengths_m[:, None])
