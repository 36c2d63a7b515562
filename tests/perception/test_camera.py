"""Pinhole geometry against closed-form truth (planes, boxes, spheres) and PyBullet's own
projection matrix."""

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
    T_gl_optical,
    depth_edge_mask,
    depth_to_points,
    look_at_optical,
    project_points,
    raycast_depth,
    transform_points,
)


def test_d435_intrinsics_and_scaling():
    k = CameraIntrinsics.d435()
    assert (k.width, k.height, k.fx, k.fy) == (640, 480, 615.0, 615.0)
    assert (k.cx, k.cy) == (319.5, 239.5)
    assert (k.near, k.far) == (0.1, 3.0)
    small = CameraIntrinsics.d435(320, 240)
    assert small.fx == pytest.approx(307.5) and small.cx == pytest.approx(159.5)
    s = k.scaled(320, 240)
    for name in ("fx", "fy", "cx", "cy"):
        assert getattr(s, name) == pytest.approx(getattr(small, name))
    # D435 depth: about 55 x 43 degrees at fx = 615
    assert k.fov_x_deg == pytest.approx(55.0, abs=1.0)
    assert k.fov_y_deg == pytest.approx(42.6, abs=1.0)
    assert s.fov_y_deg == pytest.approx(k.fov_y_deg)
    with pytest.raises(ValueError):
        CameraIntrinsics(640, 480, 615, 615, 320, 240, near=2.0, far=1.0)


def test_fronto_parallel_plane_back_projects_to_the_plane():
    k = CameraIntrinsics.d435(64, 48)
    z0 = 1.37
    pts, pix = depth_to_points(np.full((48, 64), z0), k, return_pixels=True)
    assert pts.shape == (64 * 48, 3)
    np.testing.assert_allclose(pts[:, 2], z0)
    u, v = pix[:, 0], pix[:, 1]
    np.testing.assert_allclose(pts[:, 0], (u - k.cx) * z0 / k.fx)
    np.testing.assert_allclose(pts[:, 1], (v - k.cy) * z0 / k.fy)
    # the image corners: x spans the field of view
    half_w = math.tan(math.radians(k.fov_x_deg) / 2) * z0
    assert pts[:, 0].min() == pytest.approx(-half_w * (k.width - 1) / k.width)


def test_tilted_plane_rendered_and_back_projected_lies_on_the_plane():
    """A tilted slab face seen by a tilted camera: every back-projected point satisfies the
    plane equation of that face (closed form)."""
    k = CameraIntrinsics.d435(80, 60)
    ang = 0.4
    R = np.array([[1, 0, 0], [0, math.cos(ang), -math.sin(ang)], [0, math.sin(ang), math.cos(ang)]])
    T_box = np.eye(4)
    T_box[:3, :3] = R
    T_box[:3, 3] = [0.1, 0.2, 0.0]
    slab = Box(T_box, np.array([5.0, 5.0, 0.05]))
    T_wc = look_at_optical((0.3, -0.4, 1.5), (0.0, 0.2, 0.0))
    depth = raycast_depth(k, T_wc, boxes=[slab])
    assert np.count_nonzero(depth) == depth.size  # the slab fills the view
    pts_w = transform_points(T_wc, depth_to_points(depth, k))
    n = R[:, 2]
    top = T_box[:3, 3] + 0.05 * n
    np.testing.assert_allclose((pts_w - top) @ n, 0.0, atol=1e-9)
    # and the world-frame shortcut gives the same points
    np.testing.assert_allclose(depth_to_points(depth, k, T=T_wc), pts_w, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(
    w=st.integers(8, 120),
    h=st.integers(8, 90),
    f=st.floats(50.0, 900.0),
    dx=st.floats(-5.0, 5.0),
    seed=st.integers(0, 10_000),
)
def test_back_projection_and_projection_round_trip(w, h, f, dx, seed):
    rng = np.random.default_rng(seed)
    k = CameraIntrinsics(w, h, f, f * 1.1, (w - 1) / 2 + dx, (h - 1) / 2 - dx, 0.1, 3.0)
    depth = rng.uniform(0.1, 3.0, (h, w))
    depth[rng.random((h, w)) < 0.2] = 0.0
    pts, pix = depth_to_points(depth, k, return_pixels=True)
    uv, z = project_points(pts, k)
    np.testing.assert_allclose(uv, pix, atol=1e-9)
    np.testing.assert_allclose(z, depth[pix[:, 1], pix[:, 0]])


def test_invalid_pixels_mask_and_stride():
    k = CameraIntrinsics.d435(40, 30)
    depth = np.full((30, 40), 1.0)
    depth[0, 0] = 0.0
    depth[0, 1] = np.nan
    depth[0, 2] = np.inf
    depth[0, 3] = 0.05  # below near
    depth[0, 4] = 3.5  # beyond far
    pts = depth_to_points(depth, k)
    assert pts.shape[0] == 40 * 30 - 5
    assert np.all(np.isfinite(pts))
    mask = np.zeros((30, 40), dtype=bool)
    mask[10:20, 10:20] = True
    assert depth_to_points(depth, k, mask=mask).shape[0] == 100
    pts2, pix2 = depth_to_points(depth, k, stride=2, return_pixels=True)
    assert np.all(pix2 % 2 == 0)
    assert pts2.shape[0] == 20 * 15 - 3  # (0,0), (0,2), (0,4) are invalid


def test_edge_rejection_drops_flying_pixels():
    """A foreground square at 1.0 m before a wall at 2.0 m, with the mixed-depth pixels a
    real sensor leaves along the boundary. The threshold removes exactly those."""
    k = CameraIntrinsics.d435(60, 40)
    depth = np.full((40, 60), 2.0)
    depth[10:30, 20:40] = 1.0
    flying = np.zeros_like(depth, dtype=bool)
    flying[10:30, 19] = flying[10:30, 40] = True
    flying[9, 20:40] = flying[30, 20:40] = True
    depth[flying] = 1.5
    raw = depth_to_points(depth, k)
    assert np.any((raw[:, 2] > 1.05) & (raw[:, 2] < 1.95))
    pts, pix = depth_to_points(depth, k, edge_threshold=0.1, return_pixels=True)
    z = pts[:, 2]
    assert not np.any((z > 1.05) & (z < 1.95))
    kept = np.zeros_like(flying)
    kept[pix[:, 1], pix[:, 0]] = True
    assert not np.any(kept & flying)
    # interior pixels two away from the boundary survive, on both sides
    assert kept[20, 22] and kept[20, 17] and kept[12, 30] and kept[5, 5]
    # a smooth slope (a plane seen at an angle) is not an edge
    slope = np.tile(np.linspace(1.0, 1.3, 60), (40, 1))
    assert not depth_edge_mask(slope, 0.1).any()


def test_projection_matrix_matches_pybullet():
    pybullet = pytest.importorskip("pybullet")
    for k in (CameraIntrinsics.d435(), CameraIntrinsics.d435(320, 240)):
        ref = np.array(pybullet.computeProjectionMatrixFOV(k.fov_y_deg, k.aspect, k.near, k.far))
        np.testing.assert_allclose(k.projection_matrix_gl_list(), ref, rtol=1e-6, atol=1e-7)


def test_projection_matrix_agrees_with_pinhole_and_depth_buffer():
    """An off-centre principal point: NDC from the GL matrix maps to the pinhole pixel, and
    the depth buffer linearises back to z."""
    k = CameraIntrinsics(200, 100, 180.0, 170.0, 90.3, 55.7, near=0.2, far=4.0)
    rng = np.random.default_rng(3)
    p_opt = np.column_stack(
        [rng.uniform(-0.5, 0.5, 50), rng.uniform(-0.3, 0.3, 50), rng.uniform(0.3, 3.5, 50)]
    )
    p_gl = transform_points(T_gl_optical, p_opt)
    clip = np.column_stack([p_gl, np.ones(50)]) @ k.projection_matrix_gl().T
    ndc = clip[:, :3] / clip[:, 3:]
    u = (ndc[:, 0] + 1) / 2 * k.width - 0.5
    v = (1 - ndc[:, 1]) / 2 * k.height - 0.5
    uv, _ = project_points(p_opt, k)
    np.testing.assert_allclose(np.column_stack([u, v]), uv, atol=1e-9)
    buf = (ndc[:, 2] + 1) / 2
    np.testing.assert_allclose(k.depth_from_gl_buffer(buf), p_opt[:, 2], rtol=1e-9)


def test_gl_optical_convention():
    p = transform_points(T_gl_optical, np.array([[0.1, 0.2, 1.0]]))
    np.testing.assert_allclose(p, [[0.1, -0.2, -1.0]])  # forward is -z, down is -y
    np.testing.assert_allclose(T_gl_optical @ T_gl_optical, np.eye(4))
    with pytest.raises(ValueError):
        T_gl_optical[0, 0] = 2.0


def test_look_at_puts_target_at_principal_point_and_up_up():
    k = CameraIntrinsics.d435(320, 240)
    for eye, target in [((0.5, -1.2, 1.8), (0.0, 0.0, 0.75)), ((0, 0, 2.0), (0, 0, 0.0))]:
        T = look_at_optical(eye, target)
        R = T[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        T_cw = np.linalg.inv(T)
        uv, z = project_points(transform_points(T_cw, np.array([target])), k)
        np.testing.assert_allclose(uv[0], [k.cx, k.cy], atol=1e-9)
        assert z[0] == pytest.approx(np.linalg.norm(np.subtract(target, eye)))
    T = look_at_optical((0.5, -1.2, 1.8), (0.0, 0.0, 0.75))
    uv, _ = project_points(transform_points(np.linalg.inv(T), np.array([[0, 0, 1.0]])), k)
    assert uv[0, 1] < k.cy  # a point above the target is higher in the image


def test_raycast_depth_of_primitives_is_exact():
    k = CameraIntrinsics.d435(64, 48)
    T = look_at_optical((0.0, 0.0, 2.0), (0.0, 0.0, 0.0))
    depth = raycast_depth(k, T, boxes=[Box.aabb((-3, -3, -0.1), (3, 3, 0.3))])
    np.testing.assert_allclose(depth, 1.7)  # the box top at z = 0.3 fills the view
    c = np.array([0.0, 0.0, 0.5])
    depth = raycast_depth(k, T, spheres=[Sphere(c, 0.2)])
    assert depth[0, 0] == 0.0  # no return
    pts = transform_points(T, depth_to_points(depth, k))
    assert pts.shape[0] > 20
    np.testing.assert_allclose(np.linalg.norm(pts - c, axis=1), 0.2, atol=1e-9)
    assert np.all(pts[:, 2] > 0.5)  # the near side
    # the nearest point of the sphere is at depth 1.3: the minimum depth is just above it
    assert 1.3 <= depth[depth > 0].min() < 1.301
    cap = Capsule(np.array([-1.0, 0.0, 0.5]), np.array([1.0, 0.0, 0.5]), 0.1)
    depth = raycast_depth(k, T, capsules=[cap])
    # along the capsule's axis the top of the cylinder: z_depth = 2 - 0.6 on the centre row
    pts = transform_points(T, depth_to_points(depth, k))
    d_axis = np.hypot(pts[:, 1], pts[:, 2] - 0.5)
    on_cyl = np.abs(pts[:, 0]) < 1.0
    np.testing.assert_allclose(d_axis[on_cyl], 0.1, atol=1e-9)


def test_transform_points_large_and_small_agree():
    rng = np.random.default_rng(0)
    T = look_at_optical((0.3, 0.2, 1.0), (0.0, 0.5, 0.0))
    for n in (5, 10_000):
        p = rng.normal(size=(n, 3))
        ref = (np.column_stack([p, np.ones(n)]) @ T.T)[:, :3]
        np.testing.assert_allclose(transform_points(T, p), ref, atol=1e-12)
