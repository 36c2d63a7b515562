"""A conservative Euclidean signed distance field of the workspace map, for the planner's and
monitor's inner loop.

Robots are modelled as sets of spheres; the environment (occupied voxels of the occupancy
map, each a cube of edge ``voxel_size``, plus the static cell's boxes: table, tray) as a
signed distance field on a regular grid. A query for a few dozen spheres is a handful of
vectorised numpy operations (tens of microseconds), against about 0.1 ms per capsule for an
exact coal distance to an octree.

The grid
--------
Nodes lie at ``lo + i * cell_size`` where ``lo`` is snapped to the voxel lattice (a multiple
of ``voxel_size``) and ``cell_size = voxel_size / k`` for an integer ``k`` (default 1: the
node lattice is the voxel-corner lattice). Every voxel face therefore lies on grid planes.

Node values are exact
---------------------
Let ``U`` be the union of the occupied voxel cubes. Its boundary is made of axis-aligned
squares on grid planes; the nearest point of such a square to a node is a node (each
coordinate is either the node's own or a square's edge, both on the lattice). So the
distance from a node to ``U`` (outside) or to its boundary (inside) is the distance to the
nearest *boundary node*, and one ``scipy.ndimage.distance_transform_edt`` over the node
lattice, with the boundary nodes as features, gives the exact signed distance of ``U`` at
every node. Boxes (any orientation) get their exact signed distance at every node in closed
form, once, at construction. A node's value is ``v(g) = clip(SD'(g), -max_distance,
max_distance)`` with ``SD' = min(sd_U, sd_box_1, ...)``, the minimum of the parts' signed
distances: it equals the Euclidean distance ``D`` to the union of all obstacles outside them
and is negative inside (there it estimates the penetration depth; exact for ``U`` alone).

The conservative query (why it never over-estimates)
----------------------------------------------------
``SD'`` is 1-Lipschitz (a minimum of 1-Lipschitz functions), so for each corner ``g_i`` of
the cell that holds a point ``p``: ``SD'(p) >= SD'(g_i) - |p - g_i|``. ``distance(p)``
returns the best of these eight lower bounds,

    d(p) = max_i ( v(g_i) - |p - g_i| )  <=  min(D(p), max_distance),

the Lipschitz lower envelope of the corner values. (A corner saturated at ``-max_distance``
contributes a negative bound, which is below ``D(p) >= 0`` anyway.) (It dominates the textbook
"trilinear interpolation minus half a cell diagonal": trilinear weights w_i give
sum_i w_i (v_i - |p - g_i|) <= max_i (v_i - |p - g_i|), and sum_i w_i |p - g_i| <= half the
cell diagonal.) It is also not too pessimistic: with ``g*`` the nearest corner,
``d(p) >= v(g*) - |p - g*| >= SD'(p) - 2 |p - g*|``, and ``|p - g*|`` is at most half the
cell diagonal, so

    min(D(p), max_distance) - sqrt(3) * cell_size  <=  d(p)  <=  min(D(p), max_distance)

for every point ``p`` of the grid outside the obstacles (``error_bound`` = sqrt(3) *
cell_size: 0.052 m at 0.03 m cells; on random points around random voxels the mean error
is about 0.15 cell sizes and the largest seen about one). Inside obstacles ``d(p) <= 0``.

Saturation and sub-grid rebuilds
--------------------------------
Values saturate at ``max_distance`` (0.3 m by default, twice the monitor's 0.15 m threshold).
That makes the field local: a node's value depends only on obstacles within
``max_distance``. A rebuild after a map update therefore recomputes only the box around the
voxels that changed, widened by ``max_distance`` (plus a margin of the same width for the
features), and a large box is split into slabs (each with that margin) computed in parallel
threads when that pays (scipy's EDT releases the GIL).

Points outside the grid
-----------------------
With ``q`` the point clamped to the grid (its projection onto the grid's box), two bounds:

- **Every obstacle inside the grid** (the occupied voxels always are; boxes where they lie
  within it: ``contained``): the grid is convex, so for every obstacle point ``o`` in it
  ``|p - o|^2 >= |p - q|^2 + |q - o|^2`` (the angle at the projection is obtuse), and

      d(p) = sqrt(max(d(q), 0)^2 + |p - q|^2),

  a lower bound that grows with the distance from the grid. (By the Lipschitz bound below,
  an elbow 0.2 m outside the map's volume came out 2 mm from "the map", over nothing.)
- **Boxes reaching beyond the grid:** the Lipschitz argument, ``d(p) = d(q) - |p - q|``,
  still a lower bound for every obstacle the field holds.

Occupied voxels outside the grid are not represented: make the grid cover the occupancy
map's bounds.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from takeapart.perception.camera import Box

__all__ = ["DistanceField", "FieldUpdate", "box_signed_distance"]

# The eight corners of a cell, in cell units, in the order of _offsets.
_CORNERS = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=float)
_CORNERS.flags.writeable = False
# Squared corner distances from [f^2, (1 - f)^2] (N,6): corner bit 0 on an axis picks f^2.
_SELECT_SQ = np.zeros((6, 8))
for _i, _c in enumerate(_CORNERS):
    for _a in range(3):
        _SELECT_SQ[_a + 3 * int(_c[_a]), _i] = 1.0
_SELECT_SQ.flags.writeable = False
_SELECT_SQ_T = np.ascontiguousarray(_SELECT_SQ.T)
_SELECT_SQ_T.flags.writeable = False
# Trilinear factor columns of [(1 - f), f] (N,6) for each corner and axis.
_FAC_COLS = np.array([[a + 3 * int(c[a]) for a in range(3)] for c in _CORNERS])
_FAC_COLS.flags.writeable = False
_SIGN = 2.0 * _CORNERS - 1.0
_SIGN.flags.writeable = False
_ONES3 = np.ones(3)
_ONES3.flags.writeable = False


def _box_within(box: Box, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether an oriented box lies inside the axis-aligned box [lo, hi]."""
    T = np.asarray(box.T_world_box, dtype=np.float64)
    h = np.asarray(box.half_extents, dtype=np.float64)
    reach = np.abs(T[:3, :3]) @ h  # the oriented box's half extent along each world axis
    return bool(np.all(T[:3, 3] - reach >= lo - 1e-12) and np.all(T[:3, 3] + reach <= hi + 1e-12))


def box_signed_distance(points: np.ndarray, box: Box) -> np.ndarray:
    """Exact signed distance (N,) from points (N,3) to an oriented box (negative inside)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    T = np.asarray(box.T_world_box, dtype=np.float64)
    h = np.asarray(box.half_extents, dtype=np.float64)
    q = np.abs((p - T[:3, 3]) @ T[:3, :3]) - h
    outside = np.sqrt(np.sum(np.maximum(q, 0.0) ** 2, axis=1))
    inside = np.minimum(q.max(axis=1), 0.0)
    return outside + inside


@dataclass(frozen=True)
class FieldUpdate:
    """What one ``update`` did."""

    changed_voxels: int
    nodes_recomputed: int
    full: bool
    time_s: float
    threads: int = 1


class DistanceField:
    """Conservative signed distance field over ``bounds`` (see the module docstring).

    ``voxel_size`` is the occupancy map's resolution; ``cell_size`` the node spacing, which
    must divide it (default: equal to it); ``boxes`` static obstacles; ``max_distance``
    the saturation (m); ``workers`` the threads of a rebuild (default: up to 4 CPUs).

    A rebuild costs about 0.1 us per node of the recomputed box: the whole grid for a full
    rebuild (2.4 x 1.8 x 1.5 m at 0.03 m: 250 k nodes, 25 ms; at 0.015 m: 2 M nodes, about
    8x that), the changed voxels' bounding box widened by twice ``max_distance`` for an
    incremental one.
    """

    def __init__(
        self,
        bounds: tuple[Sequence[float], Sequence[float]],
        voxel_size: float = 0.03,
        cell_size: float | None = None,
        boxes: Sequence[Box] = (),
        max_distance: float = 0.3,
        workers: int | None = None,
    ) -> None:
        h = float(voxel_size)
        if h <= 0:
            raise ValueError(f"voxel_size must be positive, got {voxel_size}")
        c = h if cell_size is None else float(cell_size)
        k = round(h / c)
        if k < 1 or abs(k * c - h) > 1e-9 * h:
            raise ValueError(f"cell_size {c} must divide voxel_size {h} (h / c an integer)")
        if max_distance <= 0:
            raise ValueError(f"max_distance must be positive, got {max_distance}")
        lo_in = np.asarray(bounds[0], dtype=float).reshape(3)
        hi_in = np.asarray(bounds[1], dtype=float).reshape(3)
        if np.any(hi_in <= lo_in):
            raise ValueError(f"bounds need lo < hi, got {lo_in} and {hi_in}")
        self.voxel_size = h
        self.subdivision = int(k)
        self.cell_size = h / k
        self.max_distance = float(max_distance)
        vlo = np.floor(lo_in / h + 1e-9).astype(np.int64)
        vhi = np.ceil(hi_in / h - 1e-9).astype(np.int64)
        self._vlo = vlo  # voxel index of the grid's first voxel
        self.n_voxels = vhi - vlo  # voxels per axis
        self.lo = vlo * h
        self.hi = vhi * h
        self.shape = tuple(int(n) * self.subdivision + 1 for n in self.n_voxels)
        # nodes >= ceil(max_distance / cell) nodes (Chebyshev) from a change are at least
        # max_distance from it, so their saturated values cannot change: one node of slack
        self._margin = int(math.ceil(self.max_distance / self.cell_size - 1e-9))
        self._workers = max(1, min(4, os.cpu_count() or 1)) if workers is None else int(workers)
        self.boxes = tuple(boxes)
        # every obstacle inside the grid's box: the projection bound outside it (docstring)
        self.contained = all(_box_within(b, self.lo, self.hi) for b in self.boxes)

        # query constants
        self._inv_c = 1.0 / self.cell_size
        self._lo_u = self.lo * self._inv_c
        self._umax = np.array(self.shape, dtype=float) - 1.0
        self._imax = np.array(self.shape, dtype=np.intp) - 2
        strides = np.array([self.shape[1] * self.shape[2], self.shape[2], 1], dtype=np.intp)
        self._strides = strides
        self._offsets = (_CORNERS.astype(np.intp) @ strides).astype(np.intp)
        self._offsets_col = self._offsets[:, None]

        self._occ = np.zeros(tuple(int(n) for n in self.n_voxels), dtype=bool)
        # all grids in cell units (queries subtract corner distances measured in cells)
        self._dmax_c = self.max_distance * self._inv_c
        self._static = self._static_values() * self._inv_c
        self._vox = np.full(self.shape, self._dmax_c)
        self._values = np.minimum(self._static, self._vox)
        self._flat = self._values.ravel()

    # ------------------------------------------------------------------ properties
    @property
    def error_bound(self) -> float:
        """Largest amount by which ``distance`` under-estimates the true distance (below
        ``max_distance``): sqrt(3) * cell_size."""
        return math.sqrt(3.0) * self.cell_size

    @property
    def values(self) -> np.ndarray:
        """Node values in metres (a read-only copy of the grid, shape ``self.shape``)."""
        v = self._values * self.cell_size
        v.flags.writeable = False
        return v

    def kernel_arrays(self) -> tuple[np.ndarray, np.ndarray, float, float, np.ndarray, bool]:
        """What a compiled kernel needs to evaluate ``distance`` itself: the node values in
        cell units (C-contiguous, updated in place by ``update``: do not write), the grid
        origin in cell units, 1 / cell_size, cell_size, the shape (int64) and ``contained``.
        The query is the Lipschitz envelope ``max_i(values[g_i] - |u - g_i|) * cell_size``
        with ``u`` the point in cell units clamped to the grid, extended outside the grid by
        the projection bound (``contained``) or the Lipschitz one (the module docstring).
        (The attributes ``_values``, ``_lo_u`` and ``_inv_c`` are the same arrays.)"""
        return (
            self._values,
            self._lo_u,
            self._inv_c,
            self.cell_size,
            np.asarray(self.shape, dtype=np.int64),
            self.contained,
        )

    def node_positions(self) -> np.ndarray:
        """World positions (shape + (3,)) of every node."""
        axes = [self.lo[i] + np.arange(self.shape[i]) * self.cell_size for i in range(3)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)

    @property
    def occupied(self) -> np.ndarray:
        """The voxel occupancy the field was last built from (read-only view)."""
        v = self._occ.view()
        v.flags.writeable = False
        return v

    # ------------------------------------------------------------------ building
    def _static_values(self) -> np.ndarray:
        out = np.full(self.shape, self.max_distance)
        if not self.boxes:
            return out
        nx = self.shape[0]
        ys = self.lo[1] + np.arange(self.shape[1]) * self.cell_size
        zs = self.lo[2] + np.arange(self.shape[2]) * self.cell_size
        Y, Z = np.meshgrid(ys, zs, indexing="ij")
        yz = np.column_stack([Y.ravel(), Z.ravel()])
        for i in range(nx):
            x = self.lo[0] + i * self.cell_size
            pts = np.column_stack([np.full(yz.shape[0], x), yz])
            d = np.full(pts.shape[0], self.max_distance)
            for b in self.boxes:
                d = np.minimum(d, box_signed_distance(pts, b))
            out[i] = d.reshape(self.shape[1], self.shape[2])
        return np.clip(out, -self.max_distance, self.max_distance)

    def _voxel_grid(self, voxel_centers: np.ndarray) -> np.ndarray:
        occ = np.zeros(self._occ.shape, dtype=bool)
        c = np.asarray(voxel_centers, dtype=np.float64).reshape(-1, 3)
        if c.shape[0] == 0:
            return occ
        idx = np.floor(c / self.voxel_size).astype(np.int64) - self._vlo
        ok = np.all((idx >= 0) & (idx < self.n_voxels), axis=1)
        idx = idx[ok]
        occ[idx[:, 0], idx[:, 1], idx[:, 2]] = True
        return occ

    def _region_sd(self, n0: np.ndarray, n1: np.ndarray) -> np.ndarray:
        """Exact (saturated) signed distance, in cells, of the voxel union at nodes [n0, n1),
        using only the voxels within those nodes (valid where a node is at least
        ``_margin`` nodes from a cut that is not the grid's edge)."""
        k = self.subdivision
        ns = np.array(self.shape) - 1  # sub-cells per axis
        # nodes [n0, n1) touch sub-cells [n0 - 1, n1); sub-cell s lies in voxel s // k;
        # sub-cells outside the grid are free
        s0 = n0 - 1
        sub = np.zeros(tuple(int(x) for x in (n1 - n0 + 1)), dtype=bool)
        a = np.maximum(s0, 0)
        b = np.minimum(n1, ns)
        if np.all(b > a):
            v0 = a // k
            v1 = (b - 1) // k + 1
            block = self._occ[v0[0] : v1[0], v0[1] : v1[1], v0[2] : v1[2]]
            if k > 1:
                for ax in range(3):
                    block = np.repeat(block, k, axis=ax)
            src = tuple(slice(int(a[i] - v0[i] * k), int(b[i] - v0[i] * k)) for i in range(3))
            dst = tuple(slice(int(a[i] - s0[i]), int(b[i] - s0[i])) for i in range(3))
            sub[dst] = block[src]
        shp = tuple(int(x) for x in (n1 - n0))
        any8 = np.zeros(shp, dtype=bool)
        all8 = np.ones(shp, dtype=bool)
        for a in (0, 1):
            for b in (0, 1):
                for c in (0, 1):
                    s = sub[a : a + shp[0], b : b + shp[1], c : c + shp[2]]
                    any8 |= s
                    all8 &= s
        boundary = any8 & ~all8
        if not boundary.any():
            return np.where(all8, -self._dmax_c, self._dmax_c)
        d = ndimage.distance_transform_edt(~boundary)  # in cells
        np.minimum(d, self._dmax_c, out=d)
        np.negative(d, out=d, where=all8)
        return d

    def _recompute(self, d0: np.ndarray, d1: np.ndarray) -> tuple[int, int]:
        """Recompute voxel distances of nodes [d0, d1): computed over that box widened by
        the margin, split along x into slabs for the worker threads."""
        shape = np.array(self.shape)
        m = self._margin
        c0 = np.maximum(d0 - m, 0)
        c1 = np.minimum(d1 + m, shape)
        # slabs along x, each computed with the margin on both sides: worth it only when a
        # slab (core + 2 margins) is much shorter than the whole box
        nx = int(d1[0] - d0[0])
        parts, best = 1, 0.6 * nx  # demand a 40 % gain over one thread
        for p in range(2, self._workers + 1):
            if nx / p + 2 * m < best:
                parts, best = p, nx / p + 2 * m
        cuts = np.linspace(int(d0[0]), int(d1[0]), parts + 1).round().astype(int)

        def job(j: int) -> None:
            x0, x1 = int(cuts[j]), int(cuts[j + 1])
            a = np.array([max(x0 - m, 0), c0[1], c0[2]])
            b = np.array([min(x1 + m, shape[0]), c1[1], c1[2]])
            sd = self._region_sd(a, b)
            self._vox[x0:x1, d0[1] : d1[1], d0[2] : d1[2]] = sd[
                x0 - a[0] : x1 - a[0], d0[1] - a[1] : d1[1] - a[1], d0[2] - a[2] : d1[2] - a[2]
            ]

        if parts == 1:
            job(0)
        else:
            with ThreadPoolExecutor(parts) as ex:
                list(ex.map(job, range(parts)))
        sl = tuple(slice(int(a), int(b)) for a, b in zip(d0, d1, strict=True))
        np.minimum(self._static[sl], self._vox[sl], out=self._values[sl])
        return int(np.prod(d1 - d0)), parts

    def update(self, voxel_centers: np.ndarray, full: bool = False) -> FieldUpdate:
        """Rebuild from the occupied voxel centres (N,3) of an occupancy map with this
        ``voxel_size``; only the part of the grid near changed voxels is recomputed unless
        ``full``. Voxels outside the grid are ignored."""
        t0 = time.perf_counter()
        occ = self._voxel_grid(voxel_centers)
        changed = occ ^ self._occ
        n_changed = int(np.count_nonzero(changed))
        self._occ = occ
        shape = np.array(self.shape)
        if full:
            d0, d1 = np.zeros(3, dtype=int), shape
        elif n_changed == 0:
            return FieldUpdate(0, 0, False, time.perf_counter() - t0)
        else:
            k = self.subdivision
            nz = [
                np.flatnonzero(changed.any(axis=tuple(j for j in range(3) if j != i)))
                for i in range(3)
            ]
            vmin = np.array([a[0] for a in nz])
            vmax = np.array([a[-1] for a in nz])
            d0 = np.maximum(vmin * k - self._margin, 0)
            d1 = np.minimum((vmax + 1) * k + 1 + self._margin, shape)
            full = bool(np.prod(d1 - d0) >= 0.6 * np.prod(shape))
            if full:
                d0, d1 = np.zeros(3, dtype=int), shape
        n, threads = self._recompute(d0, d1)
        return FieldUpdate(n_changed, n, full, time.perf_counter() - t0, threads)

    def update_from_map(self, occupancy_map, full: bool = False) -> FieldUpdate:
        """``update`` from anything with ``occupied_centers()`` (an ``OccupancyMap``)."""
        return self.update(occupancy_map.occupied_centers(), full=full)

    # ------------------------------------------------------------------ queries
    # The hot path avoids numpy broadcasting over a trailing axis of length 3 (slow for
    # small arrays): squared corner distances come from one (N,6) x (6,8) product.
    def _cell(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Fractional position in the cell (N,3), the 8 corner values (8,N, cell units) and
        the squared distance to the grid (N,) (0 inside it)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        u = p * self._inv_c
        u -= self._lo_u
        uc = np.minimum(np.maximum(u, 0.0), self._umax)
        i0 = np.minimum(uc.astype(np.intp), self._imax)
        f = uc - i0
        vals = self._flat[self._offsets_col + i0 @ self._strides]  # (8,N)
        u -= uc
        u *= u
        return f, vals, u @ _ONES3

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Conservative signed distance (N,) of points (N,3): never more than the true
        distance to the obstacles, at most ``error_bound`` less (below ``max_distance``,
        inside the grid)."""
        f, vals, out2 = self._cell(points)
        ab = np.empty((f.shape[0], 6))
        ab[:, :3] = f
        np.subtract(1.0, f, out=ab[:, 3:])
        ab *= ab
        d = _SELECT_SQ_T @ ab.T  # (8,N) squared distances to the corners, in cells
        np.sqrt(d, out=d)
        np.subtract(vals, d, out=d)
        est = d.max(axis=0)
        if self.contained:
            out = out2 > 0.0
            est[out] = np.sqrt(np.maximum(est[out], 0.0) ** 2 + out2[out])
        else:
            est -= np.sqrt(out2)
        est *= self.cell_size
        return est

    def spheres_distance(self, centers: np.ndarray, radii: np.ndarray | float) -> np.ndarray:
        """Conservative distance (N,) from each sphere's surface to the obstacles."""
        return self.distance(centers) - radii

    def spheres_min_distance(
        self, centers: np.ndarray, radii: np.ndarray | float
    ) -> tuple[float, int]:
        """The smallest conservative sphere-to-obstacle distance and which sphere has it."""
        d = self.spheres_distance(centers, radii)
        i = int(d.argmin())
        return float(d[i]), i

    def _weights(self, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-corner factors (N,8,3): (1 - f) or f on each axis."""
        fac = np.empty((f.shape[0], 6))
        np.subtract(1.0, f, out=fac[:, :3])
        fac[:, 3:] = f
        return fac[:, _FAC_COLS], fac  # (N,8,3)

    def trilinear(self, points: np.ndarray) -> np.ndarray:
        """Plain trilinear interpolation of the node values (smooth, *not* guaranteed to be
        conservative: ``distance`` is). Outside the grid, minus the distance to it."""
        f, vals, out2 = self._cell(points)
        fc, _ = self._weights(f)
        w = fc[..., 0] * fc[..., 1] * fc[..., 2]
        est = np.einsum("nk,kn->n", w, vals) - np.sqrt(out2)
        return est * self.cell_size

    def gradient(self, points: np.ndarray) -> np.ndarray:
        """Unit direction (N,3) of steepest increase of the trilinear field: away from the
        nearest obstacle (out of it, inside one). Zero where it vanishes (saturated
        regions, ridges between obstacles). Outside the grid, taken at the clamped point."""
        f, vals, _ = self._cell(points)
        fc, _ = self._weights(f)
        g = np.empty((vals.shape[1], 3))
        g[:, 0] = np.einsum("kn,nk->n", vals, _SIGN[:, 0] * fc[..., 1] * fc[..., 2])
        g[:, 1] = np.einsum("kn,nk->n", vals, fc[..., 0] * _SIGN[:, 1] * fc[..., 2])
        g[:, 2] = np.einsum("kn,nk->n", vals, fc[..., 0] * fc[..., 1] * _SIGN[:, 2])
        n = np.sqrt(np.einsum("ni,ni->n", g, g))
        ok = n > 1e-9
        g[ok] /= n[ok, None]
        g[~ok] = 0.0
        return g

    def nearest_obstacle_point(self, points: np.ndarray) -> np.ndarray:
        """Approximate nearest obstacle point (N,3): the point moved against the gradient
        by the interpolated distance (error of the order of the cell size). NaN rows where
        no obstacle lies within ``max_distance`` (or the gradient vanishes)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        d = self.trilinear(p)
        g = self.gradient(p)
        q = p - g * d[:, None]
        bad = (d >= self.max_distance - self.cell_size) | ~np.any(g != 0.0, axis=1)
        q[bad] = np.nan
        return q

    def copy(self) -> DistanceField:
        """An independent copy (e.g. a snapshot for a planner while the monitor updates)."""
        other = object.__new__(DistanceField)
        other.__dict__.update(self.__dict__)
        other._occ = self._occ.copy()
        other._vox = self._vox.copy()
        other._values = self._values.copy()
        other._flat = other._values.ravel()
        return other
