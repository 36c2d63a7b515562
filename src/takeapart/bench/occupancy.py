"""Occupancy figures: depth frames into the OctoMap (self filter, downsample, ray clearing),
the rate of the whole sensor update with the distance field, and the field's rebuild and
sphere query.

The scene is synthetic and exact: a table-top cell (floor, table, tray, three modules, a
busbar) with two arms (7 capsules each) and a part held by one of them, rendered by ray
casting in numpy from a fixed eye-to-hand camera (RealSense D435-like intrinsics). Every
baseline runs on the same frames in the same process.
"""

from __future__ import annotations

import time

import numpy as np
import pyoctomap

from takeapart.bench import Figure, median_time_s
from takeapart.perception.camera import (
    Box,
    CameraIntrinsics,
    Capsule,
    depth_to_points,
    look_at_optical,
    raycast_depth,
)
from takeapart.perception.distance_field import DistanceField
from takeapart.perception.occupancy import ExcludedBodies, OccupancyMap

BOUNDS = ((-1.2, -0.9, 0.0), (1.2, 0.9, 1.5))  # the 2.4 x 1.8 x 1.5 m workspace
T_CAMERA = look_at_optical((0.0, -1.35, 1.95), (0.0, 0.0, 0.8))
STATIC = [
    Box.aabb((-3.0, -3.0, -0.1), (3.0, 3.0, 0.0)),  # floor
    Box.aabb((-0.8, -0.5, 0.0), (0.8, 0.5, 0.76)),  # table
    Box.aabb((-0.35, -0.25, 0.76), (0.35, 0.25, 0.80)),  # tray floor
]
PACK = [
    Box.aabb((-0.32, -0.22, 0.80), (-0.11, 0.22, 0.835)),  # leaf cell modules
    Box.aabb((-0.10, -0.22, 0.80), (0.11, 0.22, 0.835)),
    Box.aabb((0.12, -0.22, 0.80), (0.33, 0.22, 0.835)),
    Box.aabb((-0.2, -0.02, 0.835), (0.2, 0.02, 0.845)),  # busbar
]


def _arm(sign: float, y: float) -> list[Capsule]:
    pts = np.array(
        [
            [1.0, 0.0, 0.70],
            [1.0, 0.0, 0.95],
            [0.85, 0.1, 1.35],
            [0.45, 0.1, 1.25],
            [0.35, 0.05, 1.10],
            [0.30, 0.05, 1.02],
            [0.28, 0.0, 0.97],
            [0.28, 0.0, 0.93],
        ]
    )
    pts[:, 0] *= sign
    pts[:, 1] += y
    radii = [0.09, 0.08, 0.07, 0.06, 0.05, 0.05, 0.04]
    return [Capsule(pts[i], pts[i + 1], r) for i, r in enumerate(radii)]


ARMS = _arm(-1.0, 0.05) + _arm(1.0, -0.1)
HELD = Box.aabb((-0.33, -0.04, 0.86), (-0.23, 0.06, 0.90))  # under the left tool


def _spheres(capsules: list[Capsule], per_capsule: int) -> tuple[np.ndarray, np.ndarray]:
    c, r = [], []
    for cap in capsules:
        for t in np.linspace(0.0, 1.0, per_capsule):
            c.append(cap.a + t * (cap.b - cap.a))
            r.append(cap.radius)
    return np.array(c), np.array(r)


def _frame(k: CameraIntrinsics, extra: list[Box] = ()) -> np.ndarray:
    return raycast_depth(k, T_CAMERA, boxes=[*STATIC, *PACK, *extra, HELD], capsules=ARMS)


def figures(quick: bool) -> list[Figure]:
    repeats = 3 if quick else 9
    exclude = ExcludedBodies.from_shapes(capsules=ARMS, boxes=[HELD], padding=0.04)
    origin = T_CAMERA[:3, 3]
    out: list[Figure] = []
    t_raw_320 = 0.0

    # 1. one frame into the map, 320x240 and 640x480
    for w, h in ((320, 240), (640, 480)):
        k = CameraIntrinsics.d435(w, h)
        depth = _frame(k)
        m = OccupancyMap(resolution=0.03, max_range=3.0, bounds=BOUNDS)
        stats = m.integrate_depth(depth, k, T_CAMERA, exclude=exclude, edge_threshold=0.05)
        t_ours = median_time_s(
            lambda m=m, depth=depth, k=k: m.integrate_depth(
                depth, k, T_CAMERA, exclude=exclude, edge_threshold=0.05
            ),
            repeats,
        )
        raw = depth_to_points(depth, k, T=T_CAMERA)
        tree = pyoctomap.OcTree(0.03)
        t_raw = median_time_s(
            lambda tree=tree, raw=raw: tree.insertPointCloud(raw, origin, 3.0),
            max(2, repeats // 3),
        )
        if w == 320:
            t_raw_320 = t_raw
        out.append(
            Figure(
                f"occupancy_integration_ms_{w}x{h}",
                t_ours * 1e3,
                "ms",
                baseline="pyoctomap insertPointCloud of the raw cloud (no filter, no "
                "downsample; back-projection not counted)",
                baseline_value=t_raw * 1e3,
                note=f"depth -> points, edge rejection, self filter ({len(ARMS)} capsules + "
                f"1 box), voxel downsample, ray clearing; {stats.n_points} points -> "
                f"{stats.n_hit_voxels} hit voxels, {stats.n_self_filtered} filtered, "
                f"{raw.shape[0]} raw points in the baseline",
            )
        )

    # 2. the sensor update at the camera's rate: a box moving across the pack, 320x240
    k = CameraIntrinsics.d435(320, 240)
    n_frames = 6 if quick else 16
    frames = [
        _frame(k, [Box.aabb((-0.5 + 0.03 * i, 0.0, 0.845), (-0.35 + 0.03 * i, 0.15, 1.0))])
        for i in range(n_frames)
    ]
    m = OccupancyMap(resolution=0.03, max_range=3.0, bounds=BOUNDS)
    field = DistanceField(BOUNDS, voxel_size=0.03, boxes=STATIC, max_distance=0.3)
    m.integrate_depth(frames[0], k, T_CAMERA, exclude=exclude, edge_threshold=0.05)
    field.update_from_map(m, full=True)
    t_int, t_field = [], []
    t0 = time.perf_counter()
    for depth in frames[1:]:
        a = time.perf_counter()
        m.integrate_depth(depth, k, T_CAMERA, exclude=exclude, edge_threshold=0.05)
        b = time.perf_counter()
        field.update_from_map(m)
        t_int.append(b - a)
        t_field.append(time.perf_counter() - b)
    rate = (n_frames - 1) / (time.perf_counter() - t0)
    rate_note = (
        f"320x240 frames with a moving box: integration median {np.median(t_int) * 1e3:.1f} ms"
        f" + distance-field update median {np.median(t_field) * 1e3:.1f} ms a frame"
    )
    update_fig = Figure(
        "sdf_update_ms_moving_obstacle",
        float(np.median(t_field)) * 1e3,
        "ms",
        note="incremental field update after each frame of the moving box (recomputes "
        "the changed voxels' box widened by 2 x max_distance)",
    )

    # 3. full rebuild of the workspace field
    from scipy import ndimage

    centres = m.occupied_centers()
    threads = field.update(centres, full=True).threads
    t_rebuild = median_time_s(lambda: field.update(centres, full=True), repeats)
    occ = field.occupied
    t_edt = median_time_s(lambda: ndimage.distance_transform_edt(~occ), repeats)
    out.append(
        Figure(
            "occupancy_rate_hz",
            rate,
            "Hz",
            baseline="paper: MoveIt occupancy map updater feeding two planning scenes (~10 Hz)",
            baseline_value=10.0,
            note=f"{rate_note}; the naive pipeline in this run (raw insertPointCloud + plain "
            f"EDT of the grid) would run at {1.0 / (t_raw_320 + t_edt):.1f} Hz",
        )
    )
    out.append(update_fig)
    out.append(
        Figure(
            "sdf_rebuild_ms",
            t_rebuild * 1e3,
            "ms",
            baseline="scipy distance_transform_edt of the voxel grid alone (unsigned, "
            "distances to voxel centres: not conservative)",
            baseline_value=t_edt * 1e3,
            note=f"grid {field.shape} nodes at {field.cell_size} m, exact signed node "
            f"values, static boxes, {threads} thread(s), saturated at {field.max_distance} m",
        )
    )

    # 4. 66 spheres against the field vs 14 capsules against the octree (coal)
    sc, sr = _spheres(ARMS, 33 * 2 // len(ARMS) + 1)
    sc, sr = sc[:66], sr[:66]
    t_q = median_time_s(lambda: field.spheres_min_distance(sc, sr), repeats, inner=200)
    baseline, t_b = None, None
    try:
        import coal

        octree = m.to_coal_octree()
        oct_tf = coal.Transform3s()
        req = coal.DistanceRequest()
        res = coal.DistanceResult()
        shapes = []
        for cap in ARMS:
            axis = cap.b - cap.a
            L = float(np.linalg.norm(axis))
            z = axis / L
            x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
            x /= np.linalg.norm(x)
            R = np.column_stack([x, np.cross(z, x), z])
            shapes.append((coal.Capsule(cap.radius, L), coal.Transform3s(R, (cap.a + cap.b) / 2)))

        def coal_query() -> float:
            best = np.inf
            for shape, tf in shapes:
                res.clear()
                best = min(best, coal.distance(shape, tf, octree, oct_tf, req, res))
            return best

        t_b = median_time_s(coal_query, repeats, inner=5)
        baseline = f"coal distance of {len(ARMS)} capsules to the map's octree (python loop)"
    except ImportError:  # pragma: no cover - coal comes with pin
        pass
    out.append(
        Figure(
            "sdf_query_us_66_spheres",
            t_q * 1e6,
            "us",
            baseline=baseline,
            baseline_value=None if t_b is None else t_b * 1e6,
            note=f"one spheres_min_distance for 66 spheres; conservative, error bound "
            f"{field.error_bound * 1e3:.0f} mm",
        )
    )
    return out
