"""Sets of integer voxel cells as sorted linear codes (the occupancy map's downsample and
membership tests, without sorts where a dense flag array fits)."""

from __future__ import annotations

import numpy as np

_DENSE_LIMIT = 1 << 25  # largest dense key box (cells) used for the numpy downsample


def unique_cells(
    idx: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """Distinct integer cells of ``idx`` (3,N rows): their sorted linear codes within the
    cells' bounding box, each point's code, the box origin and size, and whether the box was
    small enough for the dense path (a flag array instead of a sort)."""
    if idx.shape[1] == 0:
        z = np.zeros(0, dtype=np.int64)
        return z, z, np.zeros(3, dtype=np.int64), np.ones(3, dtype=np.int64), True
    base = idx.min(axis=1)
    dims = idx.max(axis=1) - base + 1
    lin = idx[0] - base[0]
    lin *= dims[1]
    lin += idx[1]
    lin -= base[1]
    lin *= dims[2]
    lin += idx[2]
    lin -= base[2]
    total = int(dims[0] * dims[1] * dims[2])
    if total <= _DENSE_LIMIT:
        flags = np.zeros(total, dtype=bool)
        flags[lin] = True
        return np.flatnonzero(flags), lin, base, dims, True
    return np.unique(lin), lin, base, dims, False


def decode_cells(lin: np.ndarray, base: np.ndarray, dims: np.ndarray) -> np.ndarray:
    out = np.empty((lin.shape[0], 3), dtype=np.int64)
    yz = dims[1] * dims[2]
    out[:, 0] = lin // yz
    rem = lin - out[:, 0] * yz
    out[:, 1] = rem // dims[2]
    out[:, 2] = rem - out[:, 1] * dims[2]
    return out + base


def member(lin: np.ndarray, subset: np.ndarray, dims: np.ndarray, dense: bool) -> np.ndarray:
    """Which of ``lin`` are in ``subset`` (both linear codes of the same box)."""
    if subset.size == 0:
        return np.zeros(lin.shape[0], dtype=bool)
    if dense:
        flags = np.zeros(int(dims[0] * dims[1] * dims[2]), dtype=bool)
        flags[subset] = True
        return flags[lin]
    return np.isin(lin, subset)


def sorted_isin(a: np.ndarray, sorted_b: np.ndarray) -> np.ndarray:
    """``np.isin(a, sorted_b)`` for a sorted ``sorted_b``."""
    if sorted_b.size == 0 or a.size == 0:
        return np.zeros(a.shape[0], dtype=bool)
    pos = np.minimum(np.searchsorted(sorted_b, a), sorted_b.size - 1)
    return sorted_b[pos] == a
