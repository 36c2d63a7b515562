"""Swept volume on the occupancy grid (the paper's eq. V = N_occ h^3, h = 0.03 m).

The arm's collision capsules (every link and the tool, with the camera housing) are placed
at every executed joint sample and the grid voxels whose centres lie inside any of them are
counted once. Voxel centres inside the body make the count an unbiased estimate of the true
volume (a voxel "touched" by the body would overcount by the body's surface area times about
h/2). Samples are kept only when some capsule end has moved by more than `h / 4` since the
last kept one, so a robot that stands still costs nothing and no voxel is skipped between
samples. The robots' mutual overlap is the volume of the voxels both swept.

The voxel keys are floor(x / h), the occupancy map's own keys, so a swept set and the map
line up voxel for voxel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from takeapart.robots.batch_fk import BatchFK
from takeapart.robots.geometry import ArmGeometry

VOXEL_M = 0.03


@nb.njit(cache=True)
def _mark(a, b, r, lo_key, grid, h) -> None:  # pragma: no cover - compiled
    """Set grid[k - lo_key] for every voxel k whose centre is within r[c] of segment a-b."""
    for c in range(a.shape[0]):
        rr = r[c]
        k0 = np.empty(3, dtype=np.int64)
        k1 = np.empty(3, dtype=np.int64)
        for i in range(3):
            m = min(a[c, i], b[c, i]) - rr
            M = max(a[c, i], b[c, i]) + rr
            k0[i] = max(np.int64(np.floor(m / h - 0.5)) - lo_key[i], 0)
            k1[i] = min(np.int64(np.ceil(M / h - 0.5)) - lo_key[i], grid.shape[i] - 1)
        ab = b[c] - a[c]
        L2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2]
        for ix in range(k0[0], k1[0] + 1):
            px = (ix + lo_key[0] + 0.5) * h
            for iy in range(k0[1], k1[1] + 1):
                py = (iy + lo_key[1] + 0.5) * h
                for iz in range(k0[2], k1[2] + 1):
                    if grid[ix, iy, iz]:
                        continue
                    pz = (iz + lo_key[2] + 0.5) * h
                    dx, dy, dz = px - a[c, 0], py - a[c, 1], pz - a[c, 2]
                    t = 0.0
                    if L2 > 0.0:
                        t = (dx * ab[0] + dy * ab[1] + dz * ab[2]) / L2
                        t = min(max(t, 0.0), 1.0)
                    ex = dx - t * ab[0]
                    ey = dy - t * ab[1]
                    ez = dz - t * ab[2]
                    if ex * ex + ey * ey + ez * ez <= rr * rr:
                        grid[ix, iy, iz] = 1


@dataclass(frozen=True)
class SweptSet:
    """The voxels (integer keys, (M, 3)) one robot swept, and their volume."""

    robot: str
    keys: np.ndarray
    h: float = VOXEL_M

    @property
    def volume_m3(self) -> float:
        return float(len(self.keys)) * self.h**3

    @property
    def centers(self) -> np.ndarray:
        return (self.keys + 0.5) * self.h


def _moving_samples(ends: np.ndarray, tol: float) -> np.ndarray:
    """Indices of the samples to keep: the first, and each whose capsule ends moved > tol
    from the last kept one."""
    keep = [0]
    last = ends[0]
    for i in range(1, len(ends)):
        if np.max(np.linalg.norm(ends[i] - last, axis=-1)) > tol:
            keep.append(i)
            last = ends[i]
    if keep[-1] != len(ends) - 1:
        keep.append(len(ends) - 1)
    return np.asarray(keep)


def swept_set(robot, Q: np.ndarray, h: float = VOXEL_M) -> SweptSet:
    """The voxels swept by `robot` (a `CellRobot`) along joint samples `Q` (N, 6)."""
    Q = np.asarray(Q, float).reshape(-1, 6)
    if len(Q) == 0:
        return SweptSet(robot.name, np.zeros((0, 3), dtype=np.int64), h)
    geo = ArmGeometry(robot.params, robot.tool)
    L = BatchFK(robot.params, robot.T_world_base).link_poses(Q)
    A, B, R = [], [], None
    for T in L:
        a, b, r = geo.capsules_world(T)
        A.append(a)
        B.append(b)
        R = r
    A, B = np.asarray(A), np.asarray(B)
    keep = _moving_samples(np.concatenate([A, B], axis=1), h / 4)
    A, B = A[keep], B[keep]
    lo = (
        np.floor((np.minimum(A.min(axis=(0, 1)), B.min(axis=(0, 1))) - R.max()) / h).astype(
            np.int64
        )
        - 1
    )
    hi = (
        np.ceil((np.maximum(A.max(axis=(0, 1)), B.max(axis=(0, 1))) + R.max()) / h).astype(np.int64)
        + 1
    )
    grid = np.zeros(tuple(hi - lo + 1), dtype=np.uint8)
    Rc = np.ascontiguousarray(R, dtype=np.float64)
    for a, b in zip(A, B, strict=True):
        _mark(np.ascontiguousarray(a), np.ascontiguousarray(b), Rc, lo, grid, h)
    keys = np.argwhere(grid > 0).astype(np.int64) + lo
    return SweptSet(robot.name, keys, h)


def overlap_m3(a: SweptSet, b: SweptSet) -> float:
    """Volume of the voxels both sets hold."""
    if len(a.keys) == 0 or len(b.keys) == 0:
        return 0.0
    off = np.int64(1 << 20)

    def pack(k):
        k = k + off
        return (k[:, 0] << 42) | (k[:, 1] << 21) | k[:, 2]

    return float(np.intersect1d(pack(a.keys), pack(b.keys)).size) * a.h**3


def run_swept_sets(cell, records, initial: dict[str, np.ndarray] | None = None, h=VOXEL_M):
    """Per robot, the swept set of every motion it executed (`MotionRecord.q_path`), plus
    its initial configuration (a robot that never moves still occupies its own volume)."""
    out = {}
    for r in cell.robots:
        qs = [] if initial is None or r.name not in initial else [np.asarray(initial[r.name])]
        for m in records:
            if m.robot == r.name and m.q_path:
                qs.extend(m.q_path)
        out[r.name] = swept_set(r, np.asarray(qs).reshape(-1, 6), h)
    return out
