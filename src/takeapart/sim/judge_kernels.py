"""The contact judge's box bounds, compiled (numba): the least gap between the link boxes of
each pair of bodies, and the gaps of given pairs of rows."""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, inline="always")
def _gap(lo, hi, a, b):
    s = 0.0
    for k in range(3):
        g = max(lo[b, k] - hi[a, k], lo[a, k] - hi[b, k])
        if g > 0.0:
            s += g * g
    return np.sqrt(s)


@nb.njit(cache=True)
def body_gaps(lo, hi, starts, n_rows):  # pragma: no cover - compiled
    """(B,B) least distance between any link box of body i (rows starts[i] up to the next
    start) and any of body j; the diagonal is 0."""
    nb_ = starts.shape[0]
    out = np.zeros((nb_, nb_))
    for i in range(nb_):
        i1 = starts[i + 1] if i + 1 < nb_ else n_rows
        for j in range(i + 1, nb_):
            j1 = starts[j + 1] if j + 1 < nb_ else n_rows
            best = np.inf
            for a in range(starts[i], i1):
                for b in range(starts[j], j1):
                    g = _gap(lo, hi, a, b)
                    if g < best:
                        best = g
            out[i, j] = best
            out[j, i] = best
    return out


@nb.njit(cache=True)
def row_gaps(lo, hi, ra, rb):  # pragma: no cover - compiled
    """(K,) distance between box ra[k] and box rb[k]."""
    out = np.empty(ra.shape[0])
    for k in range(ra.shape[0]):
        out[k] = _gap(lo, hi, ra[k], rb[k])
    return out


@nb.njit(cache=True)
def block_gaps(lo, hi, a0, a1, b0, b1):  # pragma: no cover - compiled
    """(a1-a0, b1-b0) distances between boxes a0..a1 and b0..b1."""
    out = np.empty((a1 - a0, b1 - b0))
    for a in range(a0, a1):
        for b in range(b0, b1):
            out[a - a0, b - b0] = _gap(lo, hi, a, b)
    return out
