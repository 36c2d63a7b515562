"""Occupancy map of the cell: an OctoMap (pyoctomap) filled from a depth camera, robots removed.

This is the paper's environment model ("Environment Collisions"): a 0.03 m OctoMap built
from the fixed depth camera by MoveIt's occupancy map updater, with the robots' own bodies
filtered out. ``OccupancyMap.integrate`` does what that updater does, in this order:

1. **Range.** Points farther than ``max_range`` from the sensor are no hit; their rays
   clear free space up to ``max_range`` (MoveIt's "clip" cells). Depth pixels with no
   return (0 or beyond the far plane: nothing within range) are clip cells too:
   ``integrate_depth`` clears their rays up to the far plane (or ``max_range``, if nearer),
   so an obstacle with empty space behind it (seen against the open room) is cleared once
   it leaves; without that no ray would ever pass through its old voxels again.
2. **Voxel-grid downsample** of the cloud at the map resolution: every raw point is reduced
   to the key of the voxel it falls in, and each distinct voxel becomes one ray to its
   centre. MoveIt's updater does the same (it collects keys in a KeySet and casts rays to
   the key centres); it makes a 640x480 frame cost about what a 320x240 frame does.
3. **Self filter.** Every raw point within ``padding`` of an excluded body (capsules,
   spheres, boxes: the robots' links, a grasped part) is removed. The test is exact per raw
   point but cheap: a voxel whose centre is deeper than half a voxel diagonal inside the
   padded body is dropped whole, one farther than that outside is kept whole, and only the
   shell in between tests its raw points. Voxels left with no point (the bodies' "model
   cells") are no hit, but their rays clear free space up to the body, as in MoveIt, so an
   obstacle that leaves the space in front of a robot disappears too.
4. **Bounds.** With ``bounds`` only voxels whose centre lies inside the workspace box are
   ever marked occupied. Rays still clear free space everywhere.
5. **Ray casting** with pyoctomap's native ``OcTree.insertPointCloud``.
6. **Stale body voxels.** Any occupied voxel whose centre lies within
   ``padding - voxel_diagonal / 2`` of an excluded body is set free (MoveIt sets model cells
   to the minimum log-odds), so the map never holds a voxel inside a robot even after the
   robot moved into space that was mapped before.

What pyoctomap's insertion actually does (measured, pyoctomap 1.2 / OctoMap 1.10)
--------------------------------------------------------------------------------------
- ``insertPointCloud(points, origin, max_range=-1, lazy_eval=False, discretize=False)``
  calls OctoMap's C++ ``insertPointCloud``: for every point, the voxels on the ray from the
  origin up to (not including) the end voxel get a miss, the end voxel a hit; a voxel that is
  both an end and on some ray in the same call counts as a hit only. So yes: it clears
  along the rays.
- A point farther than ``max_range`` (> 0) is a *max-range measurement*: its ray clears up
  to ``max_range`` along its direction and nothing is marked occupied. This is also the only
  way through the bindings to cast a clear-only ray, which steps 1, 3 and 4 use (rays to
  the model cells and to voxels outside the bounds are inserted as max-range measurements,
  grouped by their length rounded down to a voxel).
- ``discretize=True`` deduplicates the points' keys in a *Python* loop before insertion
  (320x240 table-top cloud: 57 ms, against 170 ms raw and 24 ms for the numpy downsample
  here plus the insertion of the voxel centres).
- ``lazy_eval=False`` prunes as it goes and the wrapper then runs ``updateInnerOccupancy`` on
  the whole tree after every call; we insert with ``lazy_eval=True`` and refresh the inner
  nodes once, only when someone asks for ``tree``.
- OctoMap's own bounding-box limit (``useBBXLimit``) is *not* used: with it, each ray is
  walked from the sensor and abandoned at its first voxel outside the box, so a camera
  mounted outside the workspace box (the usual place for a fixed camera) clears nothing, and
  end points outside the box are dropped. The bounds here are applied to the hits in numpy
  instead, and every ray clears.
- With OctoMap's default sensor model (hit 0.7, miss 0.4, clamping 0.12/0.97) a voxel hit
  once still reads occupied after one miss (log-odds 0.85 - 0.41 > 0), and a voxel hit for
  many frames needs about nine misses. The monitor needs a moved obstacle gone after the
  next frame, so
  the defaults here clamp the log-odds to [logit 0.4, logit 0.58]: one hit makes any voxel
  occupied, one miss makes any voxel free (the last observation wins). Raise ``clamp_max``
  for a noisy real sensor.

Bookkeeping
-----------
A voxel can only become occupied by being hit, so the set of occupied voxels after a frame
is contained in (occupied before) | (hit now). We keep that set as a sorted array of packed
OctoMap keys and, after each frame, ask the tree only about the voxels occupied before and
not hit now. ``occupied_centers``, ``is_occupied`` and ``n_occupied`` are then numpy
operations, with no walk over the octree's leaves.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pyoctomap

from takeapart.perception.camera import CameraIntrinsics, depth_to_points
from takeapart.perception.exclusion import ExcludedBodies
from takeapart.perception.exclusion_kernels import least_distance_near
from takeapart.perception.no_return_rays import PixelRays
from takeapart.perception.ray_kernels import clear_ray_ends, crossed_voxels
from takeapart.perception.self_filter import self_filter
from takeapart.perception.still_filter import StillVerdicts
from takeapart.perception.voxel_sets import decode_cells, sorted_isin, unique_cells

__all__ = ["ExcludedBodies", "IntegrationStats", "OccupancyMap"]

_KEY_OFFSET = 32768  # OctoMap's tree_max_val for its 16-level trees


def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))


@dataclass(frozen=True)
class IntegrationStats:
    """What one ``integrate`` call did."""

    n_points: int  # finite points handed in
    n_in_range: int  # of those, within max_range
    n_self_filtered: int  # raw points removed by the self filter
    n_hit_voxels: int  # voxels inserted as hits (after filter and bounds)
    n_model_voxels: int  # voxels wholly on excluded bodies (clear-only rays)
    n_clear_rays: int  # clear-only rays (max range, model cells, outside bounds)
    n_occupied: int  # occupied voxels in the map afterwards (inside bounds)
    n_added: int  # voxels that became occupied
    n_removed: int  # voxels that became free
    time_s: float


class OccupancyMap:
    """An OctoMap occupancy map with MoveIt-like self filtering and ray clearing.

    ``resolution`` is the voxel edge (m); ``max_range`` the sensor range used for
    insertion (m, <= 0: unlimited); ``bounds`` an optional workspace box ``(lo, hi)``
    (world, m) outside which nothing is marked occupied. The sensor model (``prob_hit``,
    ``prob_miss``, clamping) defaults to "last observation wins" (see the module docstring).
    """

    def __init__(
        self,
        resolution: float = 0.03,
        max_range: float = 3.0,
        bounds: tuple[Sequence[float], Sequence[float]] | None = None,
        prob_hit: float = 0.7,
        prob_miss: float = 0.4,
        clamp_min: float = 0.4,
        clamp_max: float = 0.58,
        occupancy_threshold: float = 0.5,
        prune_filter: bool = False,
        reuse_rays: bool = False,
    ) -> None:
        if resolution <= 0:
            raise ValueError(f"resolution must be positive, got {resolution}")
        self.resolution = float(resolution)
        self.max_range = float(max_range)
        self._inv_h = 1.0 / self.resolution
        self._half_diag = self.resolution * math.sqrt(3.0) / 2.0
        if bounds is not None:
            lo = np.asarray(bounds[0], dtype=float).reshape(3)
            hi = np.asarray(bounds[1], dtype=float).reshape(3)
            if np.any(hi <= lo):
                raise ValueError(f"bounds need lo < hi, got {lo} and {hi}")
            self.bounds: tuple[np.ndarray, np.ndarray] | None = (lo, hi)
        else:
            self.bounds = None
        self._tree = pyoctomap.OcTree(self.resolution)
        self._tree.setProbHit(prob_hit)
        self._tree.setProbMiss(prob_miss)
        self._tree.setClampingThresMin(clamp_min)
        self._tree.setClampingThresMax(clamp_max)
        self._tree.setOccupancyThres(occupancy_threshold)
        self._occ_log = _logit(occupancy_threshold)
        self._miss_log = _logit(prob_miss)
        self._free_update = _logit(clamp_min) - _logit(clamp_max) - 1.0
        # With these parameters does one hit always leave a voxel occupied?
        self._hit_decides = (
            min(_logit(clamp_max), _logit(clamp_min) + _logit(prob_hit)) >= self._occ_log
        )
        self._occ = np.zeros(0, dtype=np.int64)  # sorted packed keys of occupied voxels
        self._inner_dirty = False
        # the self filter's fast path: exact body distances only near each body (the same
        # decisions; False is the baseline, every voxel against every body)
        self.prune_filter = prune_filter
        # and the no-return rays of a frame whose no-return pixels are the last frame's are
        # the last frame's rays (computed once; False is the baseline)
        self.reuse_rays = reuse_rays
        self._rays_cache: tuple | None = None
        self._pixel_rays_cache: tuple | None = None
        self._still = StillVerdicts()  # the still bodies' verdicts per pixel (fast path)
        self._free_cache: tuple | None = None
        self.rays_reused = 0  # frames whose no-return rays were the last frame's

    # ---------------------------------------------------------------- keys
    @staticmethod
    def _pack(idx: np.ndarray) -> np.ndarray:
        k = idx + _KEY_OFFSET
        return (k[:, 0] << 32) | (k[:, 1] << 16) | k[:, 2]

    @staticmethod
    def _unpack(packed: np.ndarray) -> np.ndarray:
        out = np.empty((packed.shape[0], 3), dtype=np.int64)
        out[:, 0] = packed >> 32
        out[:, 1] = (packed >> 16) & 0xFFFF
        out[:, 2] = packed & 0xFFFF
        return out - _KEY_OFFSET

    def _voxel_index(self, points: np.ndarray) -> np.ndarray:
        return np.floor(points * self._inv_h).astype(np.int64)

    def _centres(self, idx: np.ndarray) -> np.ndarray:
        return (idx + 0.5) * self.resolution

    def _in_bounds(self, centres: np.ndarray) -> np.ndarray:
        if self.bounds is None:
            return np.ones(centres.shape[0], dtype=bool)
        lo, hi = self.bounds
        return np.all((centres >= lo) & (centres <= hi), axis=1)

    # ---------------------------------------------------------------- queries
    @property
    def tree(self) -> pyoctomap.OcTree:
        """The underlying pyoctomap OcTree (inner nodes brought up to date)."""
        if self._inner_dirty:
            self._tree.updateInnerOccupancy()
            self._inner_dirty = False
        return self._tree

    @property
    def n_occupied(self) -> int:
        return int(self._occ.shape[0])

    def occupied_keys(self) -> np.ndarray:
        """Integer voxel indices (N,3) of the occupied voxels: voxel i spans
        [i * resolution, (i + 1) * resolution) on each axis."""
        return self._unpack(self._occ)

    def occupied_centers(self) -> np.ndarray:
        """Centres (N,3) of the occupied voxels (inside the bounds), world frame."""
        return self._centres(self.occupied_keys())

    def is_occupied(self, points: np.ndarray) -> np.ndarray:
        """Whether the voxel containing each point (N,3) is occupied."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if self._occ.size == 0 or p.shape[0] == 0:
            return np.zeros(p.shape[0], dtype=bool)
        idx = self._voxel_index(p)
        ok = np.all(np.abs(idx) < _KEY_OFFSET, axis=1)
        packed = self._pack(np.where(ok[:, None], idx, 0))
        pos = np.searchsorted(self._occ, packed)
        pos = np.minimum(pos, self._occ.shape[0] - 1)
        return ok & (self._occ[pos] == packed)

    def free(self, points: np.ndarray) -> int:
        """Set the voxels containing `points` (N,3) free, as MoveIt does with the model
        cells: the caller knows them to be a body it filters. How many were occupied."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        hit = sorted_isin(self._occ, np.sort(self._pack(self._voxel_index(p))))
        gone = self._occ[hit]
        for c in self._centres(self._unpack(gone)):
            self._tree.updateNode(c, self._free_update, True)
        self._occ = self._occ[~hit]
        self._inner_dirty = True
        return int(gone.size)

    def clear(self) -> None:
        """Forget everything."""
        self._tree.clear()
        self._occ = np.zeros(0, dtype=np.int64)
        self._inner_dirty = False

    def to_coal_octree(self):  # -> coal.OcTree
        """The occupied voxels as a coal OcTree (for exact coal/FCL distance queries)."""
        import coal

        return coal.makeOctree(np.ascontiguousarray(self.occupied_centers()), self.resolution)

    # ---------------------------------------------------------------- integration
    def integrate_depth(
        self,
        depth_m: np.ndarray,
        intrinsics: CameraIntrinsics,
        T_world_optical: np.ndarray,
        exclude: ExcludedBodies | None = None,
        stride: int = 1,
        edge_threshold: float | None = None,
        mask: np.ndarray | None = None,
        clear_no_return: bool = True,
        still: ExcludedBodies | None = None,
    ) -> IntegrationStats:
        """Back-project a depth image (see ``camera.depth_to_points``) and ``integrate`` it;
        the sensor origin is the camera's optical centre.

        With ``clear_no_return`` the pixels (inside ``mask``, on the ``stride`` grid) whose
        depth is 0, +inf or beyond ``intrinsics.far`` (no return: nothing within range) clear
        free space along their rays up to the far plane (MoveIt's far-clip cells). NaN depth
        is unknown and clears nothing. Turn it off for a sensor that also reports 0 for
        surfaces it cannot see (dark, specular, too near).

        ``still`` are excluded bodies that stand still from frame to frame (the static cell,
        the known parts): filtered like ``exclude``, and with ``prune_filter`` their verdict
        is kept per pixel (`still_filter`)."""
        T = np.asarray(T_world_optical, dtype=float)
        free_rays = None
        free_clear = None
        if clear_no_return:
            z = np.asarray(depth_m, dtype=np.float64)
            K = intrinsics
            if z.shape == (K.height, K.width):
                # every s-th pixel: rays at most half a voxel apart on the far plane
                # (``integrate`` then keeps one ray per end voxel)
                s = max(int(stride), int(0.5 * self.resolution * min(K.fx, K.fy) / K.far), 1)
                zs = z[::s, ::s]
                none = (zs == 0) | (zs > K.far)  # NaN compares False: unknown, not cleared
                if mask is not None:
                    none &= np.asarray(mask, dtype=bool)[::s, ::s]
                key = (T.tobytes(), K, s)
                c = self._rays_cache
                if self.reuse_rays:
                    if c is not None and c[0] == key and np.array_equal(c[1], none):
                        free_clear = c[2]  # the same pixels without a return: the same rays
                        self.rays_reused += 1
                    else:
                        free_clear = self._pixel_rays(T, K, s).select(none)
                        self._rays_cache = (key, none, free_clear)
                else:
                    vs, us = np.nonzero(none)
                    if vs.size:
                        # the rays to the far plane (depth far), in the world frame
                        d = np.empty((vs.size, 3))
                        d[:, 0] = (us * s - K.cx) * (K.far / K.fx)
                        d[:, 1] = (vs * s - K.cy) * (K.far / K.fy)
                        d[:, 2] = K.far
                        free_rays = d @ T[:3, :3].T + T[:3, 3]
                    self._rays_cache = (key, none, free_rays)
        pre_drop = None
        if still is not None and not self.prune_filter:
            exclude = still if exclude is None else exclude.merged(still)  # the baseline
            still = None
        rows = depth_to_points(
            depth_m, intrinsics, stride=stride, mask=mask, edge_threshold=edge_threshold,
            T=T, rows=True, return_pixels=still is not None,
        )  # fmt: skip
        if still is not None:  # the still bodies' verdicts, per pixel of the points
            rows, uv = rows
            pixels = uv[:, 1] * np.asarray(depth_m).shape[1] + uv[:, 0]
            pre_drop = self._still.verdicts(depth_m, T, pixels, rows, still)
        return self.integrate(
            rows.T, T[:3, 3], exclude=exclude, free_rays=free_rays, _no_return=free_clear,
            _still=(still, pre_drop) if still is not None else None,
        )  # fmt: skip

    def _pixel_rays(self, T: np.ndarray, K: CameraIntrinsics, s: int) -> PixelRays:
        key = (T.tobytes(), K, s, self.max_range)
        if self._pixel_rays_cache is None or self._pixel_rays_cache[0] != key:
            self._pixel_rays_cache = (key, PixelRays.build(self, T, K, s))
        return self._pixel_rays_cache[1]

    def integrate(
        self,
        points_world: np.ndarray,
        sensor_origin_world: Sequence[float] | np.ndarray,
        exclude: ExcludedBodies | None = None,
        free_rays: np.ndarray | None = None,
        _no_return: tuple[np.ndarray, np.ndarray] | None = None,
        _still: tuple[ExcludedBodies, np.ndarray] | None = None,
    ) -> IntegrationStats:
        """Insert one point cloud (N,3, world frame) seen from ``sensor_origin_world``:
        range limit, voxel downsample, self filter, bounds, ray casting (module docstring).

        ``free_rays`` (M,3, world frame) are the far ends of rays that returned nothing: the
        space from the origin towards each (up to it, or ``max_range`` if nearer) is cleared
        and nothing is marked occupied."""
        t0 = time.perf_counter()
        o = np.asarray(sensor_origin_world, dtype=np.float64).reshape(3)
        # work on (3,N) rows: per-coordinate operations on contiguous memory
        P = np.asarray(points_world, dtype=np.float64).reshape(-1, 3).T
        if not P.flags.c_contiguous:
            P = np.ascontiguousarray(P)
        # the still bodies' verdicts per point (from integrate_depth), kept beside P
        pre = None if _still is None else np.asarray(_still[1], dtype=bool)
        if not np.isfinite(P).all():
            fin = np.isfinite(P).all(axis=0)
            P = P[:, fin]
            pre = None if pre is None else pre[fin]
        n_points = P.shape[1]
        if exclude is not None and exclude.empty:
            exclude = None

        clear_targets: list[np.ndarray] = []
        clear_lengths: list[np.ndarray] = []

        # 1. range
        if self.max_range > 0 and n_points:
            rel = P - o[:, None]
            r2 = np.einsum("ij,ij->j", rel, rel)
            far = r2 > self.max_range**2
            if far.any():
                dirs = rel[:, far] / np.sqrt(r2[far])
                ends = (o[:, None] + dirs * self.max_range).T
                # distinct voxels, in the lexicographic order np.unique(axis=0) gives (the
                # packed keys sort the same way), without its slow row sort
                ei = self._voxel_index(ends)
                if np.abs(ei).max() < _KEY_OFFSET:
                    end_idx = self._unpack(np.unique(self._pack(ei)))
                else:
                    end_idx = np.unique(ei, axis=0)
                clear_targets.append(self._centres(end_idx))
                clear_lengths.append(np.full(end_idx.shape[0], self.max_range))
                P = P[:, ~far]
                pre = None if pre is None else pre[~far]
        n_in_range = P.shape[1]
        fc = self._free_cache
        if _no_return is not None:  # from integrate_depth's per-pixel table: one per end voxel
            clear_targets.append(_no_return[0])
            clear_lengths.append(_no_return[1])
        elif (
            free_rays is not None
            and self.reuse_rays
            and fc is not None
            and fc[0] is free_rays
            and np.array_equal(fc[1], o)
        ):
            self.rays_reused += 1
            clear_targets.append(fc[2])  # the same rays from the same origin (above)
            clear_lengths.append(fc[3])
        elif free_rays is not None:
            F = np.asarray(free_rays, dtype=np.float64).reshape(-1, 3)
            F = F[np.isfinite(F).all(axis=1)]
            if F.shape[0]:
                rel = F - o
                ln = np.linalg.norm(rel, axis=1)
                ok = ln > 0
                rel, ln = rel[ok], ln[ok]
                if self.max_range > 0:
                    ln = np.minimum(ln, self.max_range)
                # one ray per distinct end voxel (as for the far points above)
                ends = o + rel * (ln / np.linalg.norm(rel, axis=1))[:, None]
                ei = self._voxel_index(ends)
                ok = np.all(np.abs(ei) < _KEY_OFFSET - 1, axis=1)
                _, first = np.unique(self._pack(ei[ok]), return_index=True)
                clear_targets.append(ends[ok][first])
                clear_lengths.append(ln[ok][first])
                self._free_cache = (free_rays, o.copy(), clear_targets[-1], clear_lengths[-1])

        # 2. voxel downsample
        idx = np.floor(P * self._inv_h).astype(np.int64)
        if idx.size and np.abs(idx).max() >= _KEY_OFFSET - 1:  # beyond OctoMap's key range
            ok = np.all(np.abs(idx) < _KEY_OFFSET - 1, axis=0)
            P, idx = P[:, ok], idx[:, ok]
            pre = None if pre is None else pre[ok]
        vox_lin, lin, base, dims, dense = unique_cells(idx)
        vox = decode_cells(vox_lin, base, dims)
        centres = self._centres(vox)

        # 3. self filter
        n_filtered, model = self_filter(
            P, lin, vox_lin, dims, dense, centres, exclude, self._half_diag, self.prune_filter, pre
        )
        model_centres = centres[model]
        hit_centres = centres[~model]
        hit_vox = vox[~model]
        if model_centres.shape[0]:
            clear_targets.append(model_centres)
            clear_lengths.append(np.linalg.norm(model_centres - o, axis=1) - self._half_diag)

        # 4. bounds
        inb = self._in_bounds(hit_centres)
        if not inb.all():
            out = hit_centres[~inb]
            clear_targets.append(out)
            clear_lengths.append(np.linalg.norm(out - o, axis=1) - self._half_diag)
            hit_centres = hit_centres[inb]
            hit_vox = hit_vox[inb]

        # 5. ray casting: clear-only rays first, then the hits (so hits win)
        n_clear = 0
        if clear_targets:
            n_clear = self._clear_rays(
                np.concatenate(clear_targets), np.concatenate(clear_lengths), o
            )
        tree = self._tree
        if hit_centres.shape[0]:
            tree.insertPointCloud(np.ascontiguousarray(hit_centres), o, -1.0, True, False)
        hit_packed = np.sort(self._pack(hit_vox))

        # 6. stale voxels inside the excluded bodies, and the occupied set
        prev = self._occ
        cand = prev[~sorted_isin(prev, hit_packed)]
        if _still is not None:  # the stale voxels inside any body, still ones too
            exclude = _still[0] if exclude is None else exclude.merged(_still[0])
        if exclude is not None and cand.size:
            cc = self._centres(self._unpack(cand))
            cut = exclude.padding - self._half_diag
            if self.prune_filter:
                sd = least_distance_near(exclude, cc, max(cut, 0.0))
            else:
                sd = exclude.surface_distance(cc)
            inside = sd < cut
            for c in cc[inside]:
                tree.updateNode(c, self._free_update, True)
            cand = cand[~inside]
        if self._hit_decides:
            still = self._query_occupied(cand)
            new_occ = np.union1d(hit_packed, cand[still])
        else:
            both = np.union1d(cand, hit_packed)
            new_occ = both[self._query_occupied(both)]
        n_added = int(new_occ.size - np.count_nonzero(sorted_isin(new_occ, prev)))
        n_removed = int(prev.size - np.count_nonzero(sorted_isin(prev, new_occ)))
        self._occ = new_occ
        self._inner_dirty = True
        return IntegrationStats(
            n_points=n_points,
            n_in_range=n_in_range,
            n_self_filtered=n_filtered,
            n_hit_voxels=int(hit_packed.size),
            n_model_voxels=int(model_centres.shape[0]),
            n_clear_rays=n_clear,
            n_occupied=int(new_occ.size),
            n_added=n_added,
            n_removed=n_removed,
            time_s=time.perf_counter() - t0,
        )

    def _query_occupied(self, packed: np.ndarray) -> np.ndarray:
        out = np.zeros(packed.shape[0], dtype=bool)
        if packed.size == 0:
            return out
        tree, thr = self._tree, self._occ_log
        for i, c in enumerate(self._centres(self._unpack(packed))):
            node = tree.search(c)
            out[i] = node is not None and node.getLogOdds() >= thr
        return out

    def _clear_rays(self, targets: np.ndarray, lengths: np.ndarray, o: np.ndarray) -> int:
        """Clear free space from ``o`` towards each target, for ``lengths`` metres (rounded
        down to a whole voxel) without marking an end voxel: what pyoctomap's max-range
        measurements do, but only where it matters, at the voxels occupied now
        (``ray_kernels``: one miss for each occupied voxel that some ray crosses)."""
        h = self.resolution
        steps = np.floor(lengths * self._inv_h + 1e-9).astype(np.int64)
        keep = steps >= 1
        if not keep.any():
            return 0
        n = int(np.count_nonzero(keep))
        if self._occ.size == 0:
            return n
        ends = clear_ray_ends(o, targets[keep], steps[keep] * h)
        occ_keys = self._unpack(self._occ)
        crossed = crossed_voxels(np.ascontiguousarray(o, dtype=np.float64), ends, occ_keys, h)
        tree = self._tree
        for c in self._centres(occ_keys[crossed]):
            tree.updateNode(c, self._miss_log, True)
        return n


# ------------------------------------------------------------------ helpers
