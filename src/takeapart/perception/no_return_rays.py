"""The no-return rays of a fixed depth camera, worked out once per pixel.

A pixel with no return (nothing within range) clears free space along its ray up to the far
plane (`OccupancyMap.integrate_depth`), one ray per distinct end voxel: the first such pixel
in raster order stands for its voxel. The rays of a camera that does not move are the same
every frame; only which pixels have no return changes (an arm swings through the open
room). `PixelRays` holds, for every pixel of the camera's grid, what the map would compute
for it (the ray's end, its length, whether its key is valid, the rank of its end voxel
among all the grid's end voxels); `select` then picks, for this frame's no-return pixels,
the first pixel of each end voxel, in end-voxel order: what the map computes from the
frame's rays, without computing them (about 12 ms a 320x240 frame).

The per-pixel values are the same arithmetic on the same inputs as the map's
(`tests/perception/test_no_return_rays.py`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from takeapart.perception.occupancy import OccupancyMap
    from takeapart.runtime.intrinsics import CameraIntrinsics


@dataclass(frozen=True)
class PixelRays:
    ends: np.ndarray  # (N,3) world end of each grid pixel's ray (clipped to max_range)
    lengths: np.ndarray  # (N,) its length (m)
    valid: np.ndarray  # (N,) bool: a ray of positive length whose end has a map key
    rank: np.ndarray  # (N,) rank of its end voxel among the grid's end voxels (-1: invalid)
    n_voxels: int  # distinct end voxels

    @classmethod
    def build(cls, occ: OccupancyMap, T: np.ndarray, K: CameraIntrinsics, s: int) -> PixelRays:
        from takeapart.perception.occupancy import _KEY_OFFSET

        vs, us = np.nonzero(np.ones((len(range(0, K.height, s)), len(range(0, K.width, s)))))
        d = np.empty((vs.size, 3))
        d[:, 0] = (us * s - K.cx) * (K.far / K.fx)
        d[:, 1] = (vs * s - K.cy) * (K.far / K.fy)
        d[:, 2] = K.far
        F = d @ T[:3, :3].T + T[:3, 3]
        o = np.asarray(T[:3, 3], dtype=np.float64)
        rel = F - o
        ln = np.linalg.norm(rel, axis=1)
        valid = np.isfinite(F).all(axis=1) & (ln > 0)
        if occ.max_range > 0:
            ln = np.minimum(ln, occ.max_range)
        with np.errstate(invalid="ignore", divide="ignore"):
            ends = o + rel * (ln / np.linalg.norm(rel, axis=1))[:, None]
        ends[~valid] = o
        ei = occ._voxel_index(ends)
        valid &= np.all(np.abs(ei) < _KEY_OFFSET - 1, axis=1)
        rank = np.full(vs.size, -1, dtype=np.int64)
        keys, inverse = np.unique(occ._pack(ei[valid]), return_inverse=True)
        rank[valid] = inverse.reshape(-1)
        return cls(ends, ln, valid, rank, int(keys.size))

    def select(self, none: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(targets, lengths) of the rays of the no-return pixels `none` (the grid's mask):
        one per end voxel, the first pixel in raster order, in end-voxel order."""
        sub = np.flatnonzero(np.asarray(none, dtype=bool).reshape(-1) & self.valid)
        if sub.size == 0:
            return np.zeros((0, 3)), np.zeros(0)
        first = np.full(self.n_voxels, sub.size, dtype=np.int64)
        np.minimum.at(first, self.rank[sub], np.arange(sub.size))
        pick = sub[first[first < sub.size]]
        return self.ends[pick], self.lengths[pick]
