"""The occupancy map against closed-form scenes: exact depth of boxes and capsules
(``raycast_depth``), exact distances to them (computed here, independently), and the
octree's own answers for the bookkeeping."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.perception.camera import (
    Box,
    CameraIntrinsics,
    Capsule,
    Sphere,
    depth_to_points,
    look_at_optical,
    project_points,
    raycast_depth,
    transform_points,
)
from takeapart.perception.occupancy import ExcludedBodies, OccupancyMap

H = 0.03
HALF_DIAG = H * math.sqrt(3) / 2
K = CameraIntrinsics.d435(320, 240)
T_CAM = look_at_optical((0.0, -0.25, 2.2), (0.0, 0.0, 0.76))
ORIGIN = T_CAM[:3, 3]
# surfaces kept off the voxel lattice (multiples of 0.03) so that a surface point's voxel
# is unambiguous
FLOOR = Box.aabb((-3.0, -3.0, -0.1), (3.0, 3.0, 0.01))
TABLE = Box.aabb((-0.8, -0.5, 0.01), (0.8, 0.5, 0.76))
PACK = Box.aabb((-0.3, -0.2, 0.76), (0.3, 0.2, 0.86))
OBSTACLE = Box.aabb((0.05, -0.1, 0.86), (0.25, 0.1, 1.07))
BASE = [FLOOR, TABLE, PACK]
ARM = [
    Capsule(np.array([-0.9, 0.0, 0.77]), np.array([-0.55, 0.05, 1.32]), 0.065),
    Capsule(np.array([-0.55, 0.05, 1.32]), np.array([-0.12, 0.0, 1.12]), 0.055),
]
PART = Box.aabb((-0.16, -0.05, 0.95), (-0.06, 0.05, 1.05))  # held under the arm's tip


def render(boxes=(), capsules=(), spheres=()):
    return raycast_depth(K, T_CAM, boxes=boxes, capsules=capsules, spheres=spheres)


def world_points(depth):
    return transform_points(T_CAM, depth_to_points(depth, K))


def box_distance(p, box):
    """Exact distance from points to an axis-aligned box (0 inside)."""
    c = box.T_world_box[:3, 3]
    q = np.abs(p - c) - box.half_extents
    return np.linalg.norm(np.maximum(q, 0.0), axis=1)


def scene_distance(p, boxes):
    return np.min([box_distance(p, b) for b in boxes], axis=0)


def capsule_distance_sampled(p, cap, n=2001):
    """Distance to a capsule's surface from a dense sampling of its segment (an over-
    estimate of the exact distance by at most |b - a| / (2 (n - 1)))."""
    t = np.linspace(0.0, 1.0, n)
    seg = cap.a + t[:, None] * (cap.b - cap.a)
    d = np.full(p.shape[0], np.inf)
    for s in range(0, p.shape[0], 2000):
        blk = p[s : s + 2000]
        d[s : s + 2000] = np.sqrt(((blk[:, None, :] - seg[None]) ** 2).sum(-1)).min(1)
    return d - cap.radius


def capsule_distance(p, cap):
    """Exact distance to a capsule's surface: to the nearest point of its segment (the
    clamped projection), minus the radius."""
    ab = cap.b - cap.a
    t = np.clip((p - cap.a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (cap.a + t[:, None] * ab), axis=1) - cap.radius


def surface_samples(box, step=0.01):
    """A grid of points on an axis-aligned box's top face."""
    c, h = box.T_world_box[:3, 3], box.half_extents
    xs = np.arange(c[0] - h[0] + step / 2, c[0] + h[0], step)
    ys = np.arange(c[1] - h[1] + step / 2, c[1] + h[1], step)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    return np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, c[2] + h[2])])


def well_inside_voxel(p, margin=0.006):
    """Points at least ``margin`` from their voxel's x and y faces: the voxel then holds a
    patch of the surface at least 2 * margin wide, wider than two pixel footprints, so
    some pixel's ray must land in it."""
    f = p[:, :2] / H - np.floor(p[:, :2] / H)
    return np.all((f > margin / H) & (f < 1 - margin / H), axis=1)


def visible(p, depth, tol=0.004):
    """Points that the camera sees (the rendered depth at their pixel is their depth)."""
    uv, z = project_points(transform_points(np.linalg.inv(T_CAM), p), K)
    px = np.round(uv).astype(int)
    ok = (px[:, 0] >= 0) & (px[:, 0] < K.width) & (px[:, 1] >= 0) & (px[:, 1] < K.height)
    out = np.zeros(p.shape[0], dtype=bool)
    out[ok] = np.abs(depth[px[ok, 1], px[ok, 0]] - z[ok]) < tol
    return out


@pytest.fixture(scope="module")
def depths():
    return {
        "base": render(BASE),
        "obstacle": render([*BASE, OBSTACLE]),
        "arm": render([*BASE, PART], capsules=ARM),
    }


def test_table_top_seen_from_above_is_occupied_and_nothing_else(depths):
    m = OccupancyMap(resolution=H)
    stats = m.integrate_depth(depths["base"], K, T_CAM)
    assert stats.n_occupied == m.n_occupied > 500
    # every occupied voxel holds a surface point: its centre is within half a diagonal
    c = m.occupied_centers()
    assert np.all(scene_distance(c, BASE) <= HALF_DIAG + 1e-9)
    # the pack's top surface and the table top are occupied wherever seen
    for box in (PACK, TABLE):
        s = surface_samples(box)
        s = s[well_inside_voxel(s) & visible(s, depths["base"])]
        assert s.shape[0] > 150
        assert m.is_occupied(s).all()
    # the free space above the pack is free
    above = surface_samples(PACK) + [0, 0, 0.1]
    assert not m.is_occupied(above).any()


def test_first_frame_holds_exactly_the_voxels_of_the_cloud(depths):
    """The downsample keeps every voxel the raw cloud touches and nothing more."""
    m = OccupancyMap(resolution=H)
    pts = world_points(depths["obstacle"])
    m.integrate(pts, ORIGIN)
    expect = np.unique(np.floor(pts / H).astype(np.int64), axis=0)
    got = np.unique(m.occupied_keys(), axis=0)
    np.testing.assert_array_equal(got, expect)


def test_self_filter_keeps_robot_and_attached_part_out(depths):
    exclude = ExcludedBodies.from_shapes(capsules=ARM, boxes=[PART], padding=0.04)
    m = OccupancyMap(resolution=H)
    stats = m.integrate_depth(depths["arm"], K, T_CAM, exclude=exclude)
    assert stats.n_self_filtered > 1000 and stats.n_model_voxels > 50
    c = m.occupied_centers()
    limit = exclude.padding - HALF_DIAG
    for cap in ARM:
        d = capsule_distance(c, cap)
        assert d.min() > limit - 1e-3  # no centre within r + padding - h sqrt(3)/2
        assert d.min() > 0  # in particular none inside the arm
    assert box_distance(c, PART).min() > limit - 1e-9
    # every raw point the filter keeps is farther than the padding from every body
    raw = world_points(depths["arm"])
    near = np.min([capsule_distance(raw, cap) for cap in ARM], axis=0)
    near = np.minimum(near, box_distance(raw, PART))
    kept_vox = m.is_occupied(raw)
    assert np.all(near[kept_vox] > exclude.padding - 2 * HALF_DIAG)
    # exactly: the map holds the voxels of the raw points farther than the padding
    expect = np.unique(np.floor(raw[near > exclude.padding] / H).astype(np.int64), axis=0)
    np.testing.assert_array_equal(np.unique(m.occupied_keys(), axis=0), expect)
    # the pack top under and around the arm is still there where the camera sees it
    s = surface_samples(PACK)
    far_from_bodies = (np.min([capsule_distance(s, cap) for cap in ARM], axis=0) > 0.04 + 2 * H) & (
        box_distance(s, PART) > 0.04 + 2 * H
    )
    s = s[well_inside_voxel(s) & visible(s, depths["arm"]) & far_from_bodies]
    assert s.shape[0] > 100
    assert m.is_occupied(s).all()


def test_without_the_filter_the_robot_would_be_in_the_map(depths):
    """The negative control: the same frame without exclusion maps the arm."""
    m = OccupancyMap(resolution=H)
    m.integrate_depth(depths["arm"], K, T_CAM)
    c = m.occupied_centers()
    d = np.min([capsule_distance(c, cap) for cap in ARM], axis=0)
    assert np.count_nonzero(d < 0.04 - HALF_DIAG) > 50
    assert np.count_nonzero(box_distance(c, PART) < 0.01) > 5


def test_moved_obstacle_is_cleared_after_the_next_frame(depths):
    m = OccupancyMap(resolution=H)
    for _ in range(4):  # seen for several frames
        m.integrate_depth(depths["obstacle"], K, T_CAM)

    def above_pack(c):  # voxels of the obstacle above the pack's top layer
        return (box_distance(c, OBSTACLE) <= 0.0) & (c[:, 2] > 0.86 + H)

    assert np.count_nonzero(above_pack(m.occupied_centers())) > 30
    stats = m.integrate_depth(depths["base"], K, T_CAM)  # it moved away
    assert stats.n_removed > 30
    assert not np.any(above_pack(m.occupied_centers()))
    # the pack top that it hid is now seen and occupied
    s = surface_samples(PACK)
    s = s[(box_distance(s, OBSTACLE) < 1e-9) & well_inside_voxel(s)]
    assert s.shape[0] > 20 and m.is_occupied(s).all()


@pytest.mark.parametrize(
    ("eye", "behind"), [((0.0, -1.5, 1.2), "nothing"), ((0.0, -0.3, 2.0), "box")], ids=str
)
def test_obstacle_hovering_above_a_box_is_cleared_when_it_leaves(eye, behind):
    """An obstacle hovers above a box (no floor, no table) and then leaves. Seen from
    above, the rays through its old voxels now end on the box top, voxels already occupied;
    seen obliquely they return nothing (depth 0: the open room behind), and only clearing
    along the no-return rays (up to the far plane) frees its voxels. Either way they are
    free after the next frame and the box top stays occupied."""
    box = Box.aabb((-0.31, -0.31, 0.0), (0.31, 0.31, 0.16))
    hover = Box.aabb((-0.065, -0.065, 0.56), (0.065, 0.065, 0.68))
    T = look_at_optical(eye, (0.0, 0.0, 0.3))
    depth1 = raycast_depth(K, T, boxes=[box, hover])
    depth2 = raycast_depth(K, T, boxes=[box])
    m = OccupancyMap(resolution=H)
    m.integrate_depth(depth1, K, T)
    c = m.occupied_centers()
    old = c[box_distance(c, hover) <= HALF_DIAG]
    assert old.shape[0] >= 10
    top = surface_samples(box)
    top = top[well_inside_voxel(top) & m.is_occupied(top)]  # the top seen in frame 1
    assert top.shape[0] > 50
    # precondition: what the pixels that saw the obstacle see now
    uv, _ = project_points(transform_points(np.linalg.inv(T), old), K)
    px = np.round(uv).astype(int)
    d2 = depth2[px[:, 1], px[:, 0]]
    if behind == "nothing":
        assert np.all(d2 == 0.0)
    else:
        assert np.all(d2 > 0.0)
        ends = transform_points(T, depth_to_points(np.where(depth2 > 0, depth2, 0.0), K))
        assert m.is_occupied(ends[box_distance(ends, box) < 1e-6]).mean() > 0.9
    # without clearing along no-return rays, an obstacle seen against nothing would stay
    other = OccupancyMap(resolution=H)
    other.integrate_depth(depth1, K, T)
    other.integrate_depth(depth2, K, T, clear_no_return=False)
    assert other.is_occupied(old).all() == (behind == "nothing")
    stats = m.integrate_depth(depth2, K, T)
    assert stats.n_removed >= old.shape[0]
    assert not m.is_occupied(old).any()
    assert m.is_occupied(top).all()
    assert np.all(box_distance(m.occupied_centers(), box) <= HALF_DIAG)


def test_rays_to_the_robot_clear_the_space_in_front_of_it():
    """A floating obstacle leaves while the arm moves in under it: the pack behind is hidden
    by the arm, so only the rays to the (filtered) arm can clear the obstacle's voxels."""
    floating = Box.aabb((-0.03, -0.03, 1.27), (0.03, 0.03, 1.33))
    arm = [Capsule(np.array([-0.6, 0.05, 1.05]), np.array([0.6, 0.05, 1.05]), 0.15)]
    m = OccupancyMap(resolution=H)
    m.integrate_depth(render([*BASE, floating]), K, T_CAM)
    old = m.occupied_centers()[box_distance(m.occupied_centers(), floating) <= HALF_DIAG]
    assert old.shape[0] >= 4
    depth2 = render(BASE, capsules=arm)
    # every ray through any part of an old voxel now ends on the arm, not on the pack
    offs = np.stack(np.meshgrid(*[np.linspace(-H / 2, H / 2, 4)] * 3), -1).reshape(-1, 3)
    through = (old[:, None, :] + offs[None]).reshape(-1, 3)
    uv, _ = project_points(transform_points(np.linalg.inv(T_CAM), through), K)
    px = np.round(uv).astype(int)
    ends, pix = depth_to_points(depth2, K, return_pixels=True, T=T_CAM)
    end_img = np.zeros((K.height, K.width, 3))
    end_img[pix[:, 1], pix[:, 0]] = ends
    on_arm = capsule_distance(end_img[px[:, 1], px[:, 0]], arm[0])
    assert np.all(np.abs(on_arm) < 2e-3)
    exclude = ExcludedBodies.from_shapes(capsules=arm)
    m.integrate_depth(depth2, K, T_CAM, exclude=exclude)
    assert not np.any(m.is_occupied(old))


def test_stale_voxels_inside_a_robot_that_moved_in_are_removed(depths):
    m = OccupancyMap(resolution=H)
    m.integrate_depth(depths["obstacle"], K, T_CAM)
    # the arm now reaches down through where the obstacle's top was; the obstacle is gone
    arm = [Capsule(np.array([0.15, -0.6, 1.05]), np.array([0.15, 0.6, 1.05]), 0.08)]
    exclude = ExcludedBodies.from_shapes(capsules=arm, padding=0.04)
    m.integrate_depth(render(BASE, capsules=arm), K, T_CAM, exclude=exclude)
    d = capsule_distance(m.occupied_centers(), arm[0])
    assert d.min() > exclude.padding - HALF_DIAG - 1e-3


def test_points_beyond_max_range_clear_but_do_not_occupy():
    m = OccupancyMap(resolution=H, max_range=3.0)
    o = np.zeros(3)
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(3000, 3)) * [0.05, 0.05, 0.0] + [0, 0, 1.0]
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    near = dirs * 1.0
    m.integrate(near, o)
    assert m.is_occupied(near).all()
    stats = m.integrate(dirs * 5.0, o)
    assert stats.n_in_range == 0 and stats.n_hit_voxels == 0
    assert not m.is_occupied(near).any()
    assert m.n_occupied == 0


def test_bounds_limit_the_map_but_not_the_clearing(depths):
    """A camera above the workspace box (OctoMap's own bounding-box mode would clear
    nothing from there)."""
    bounds = ((-0.7, -0.45, 0.5), (0.7, 0.45, 1.5))
    assert ORIGIN[2] > bounds[1][2]
    m = OccupancyMap(resolution=H, bounds=bounds)
    m.integrate_depth(depths["obstacle"], K, T_CAM)
    c = m.occupied_centers()
    assert c.shape[0] > 100
    assert np.all((c >= bounds[0]) & (c <= bounds[1]))
    assert not np.any(c[:, 2] < 0.5)  # the floor is outside
    m.integrate_depth(depths["base"], K, T_CAM)
    c = m.occupied_centers()
    assert not np.any((box_distance(c, OBSTACLE) <= 0.0) & (c[:, 2] > 0.86 + H))


def test_bookkeeping_agrees_with_the_octree(depths):
    exclude = ExcludedBodies.from_shapes(capsules=ARM, boxes=[PART])
    m = OccupancyMap(resolution=H, bounds=((-1.0, -0.8, 0.3), (1.0, 0.8, 1.6)))
    for name in ("obstacle", "arm", "base", "arm"):
        m.integrate_depth(depths[name], K, T_CAM, exclude=exclude if name == "arm" else None)
    tree = m.tree
    occ_tree = set()
    for leaf in tree.begin_leafs():
        if tree.isNodeOccupied(leaf):
            assert leaf.getSize() == pytest.approx(H)  # lazy insertion never prunes
            occ_tree.add(tuple(np.floor(np.array(leaf.getCoordinate()) / H).astype(int)))
    ours = {tuple(k) for k in m.occupied_keys()}
    assert ours == occ_tree  # everything inserted here lies inside the bounds
    rng = np.random.default_rng(1)
    q = rng.uniform((-1.0, -0.8, 0.3), (1.0, 0.8, 1.6), (3000, 3))
    q = np.vstack([q, m.occupied_centers()])
    ref = np.array([(n := tree.search(p)) is not None and tree.isNodeOccupied(n) for p in q])
    np.testing.assert_array_equal(m.is_occupied(q), ref)
    m.clear()
    assert m.n_occupied == 0 and not m.is_occupied(q).any()


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 100_000), pad=st.floats(0.0, 0.1))
def test_excluded_bodies_distance_matches_geometry(seed, pad):
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(-0.5, 0.5, (2, 3))
    cap = Capsule(a, b, float(rng.uniform(0.01, 0.2)))
    sph = Sphere(rng.uniform(-0.5, 0.5, 3), float(rng.uniform(0.01, 0.2)))
    lo = rng.uniform(-0.5, 0.3, 3)
    box = Box.aabb(lo, lo + rng.uniform(0.01, 0.4, 3))
    bodies = ExcludedBodies.from_shapes(capsules=[cap], spheres=[sph], boxes=[box], padding=pad)
    p = rng.uniform(-0.8, 0.8, (400, 3))
    truth = np.minimum.reduce(
        [
            capsule_distance_sampled(p, cap),
            np.linalg.norm(p - sph.center, axis=1) - sph.radius,
            np.where(box_distance(p, box) > 0, box_distance(p, box), -1.0),
        ]
    )
    d = bodies.surface_distance(p)
    outside = truth > 0
    # sampled truth over-estimates the capsule distance by at most 1 mm / 2000 * 1.8
    np.testing.assert_allclose(d[outside], truth[outside], atol=1e-3)
    np.testing.assert_allclose(
        capsule_distance(p, cap), capsule_distance_sampled(p, cap), atol=1e-3
    )
    assert np.all(d[~outside] <= 1e-9)
    np.testing.assert_array_equal(bodies.contains(p), d <= pad)
    both = bodies.merged(ExcludedBodies.from_shapes(spheres=[Sphere(np.zeros(3), 0.05)]))
    assert both.padding == max(pad, 0.04)
    assert np.all(both.surface_distance(p) <= d + 1e-12)


def test_freeing_the_voxels_a_body_explains_removes_what_no_ray_reaches(depths):
    """The obstacle's top, then a part held just above it: its filtered points become
    model cells whose rays stop short of the obstacle's top voxels, which no later frame
    reaches (the part hides them), so they stay. Freed, they are gone from the bookkeeping
    and the octree alike, and nothing else is touched."""
    m = OccupancyMap(resolution=H)
    m.integrate_depth(depths["obstacle"], K, T_CAM)
    top = OBSTACLE.T_world_box[:3, 3] + [0.0, 0.0, OBSTACLE.half_extents[2] - 0.005]
    held = Box.aabb((0.04, -0.11, 1.08), (0.26, 0.11, 1.12))
    exclude = ExcludedBodies.from_shapes(boxes=[held], padding=0.04)
    m.integrate_depth(render([*BASE, held]), K, T_CAM, exclude=exclude)
    under = m.occupied_centers()
    under = under[box_distance(under, held) < 0.04]
    assert under.shape[0] > 0 and m.is_occupied(top[None])[0]  # stale under the part
    before = m.n_occupied
    assert m.free(under) == under.shape[0]
    assert m.n_occupied == before - under.shape[0]
    assert not m.is_occupied(under).any()
    tree = m.tree
    assert not any(tree.isNodeOccupied(tree.search(c)) for c in under)
    rest = m.occupied_centers()
    assert rest.shape[0] == before - under.shape[0]
    assert m.free(under) == 0  # already free
