"""Depth fusion recovers box centres and poses from a mask and a depth image."""

from __future__ import annotations

import numpy as np
import pytest

from takeapart.perception.camera import Box, CameraIntrinsics, look_at_optical, raycast_depth
from takeapart.perception.fusion import FusionConfig, fuse_mask, orientation_error_deg
from takeapart.world.transforms import pose


def _rotz(a: float) -> np.ndarray:
    return pose((0, 0, 0), (0, 0, a))[:3, :3]


def _box_on_floor(K, T_cam, yaw: float, centre, size) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(its pose, the depth image, its exact mask) of a box turned by `yaw` on a floor at
    z = 0, ray cast from `T_cam`."""
    T_box = np.eye(4)
    T_box[:3, :3] = _rotz(yaw)
    T_box[:3, 3] = centre
    box = Box(T_box, np.asarray(size) / 2)
    floor = Box.aabb((-1, -1, -0.01), (1, 1, 0.0))
    depth = raycast_depth(K, T_cam, boxes=[box, floor])
    only_box = raycast_depth(K, T_cam, boxes=[box])
    return T_box, depth, (only_box > 0) & (np.abs(only_box - depth) < 1e-9)


@pytest.fixture(scope="module")
def render():
    from takeapart.world.cell import Cell
    from takeapart.world.sim import SimulatedCell

    cell = Cell.load()
    robot = cell.robots[0]
    K = robot.camera.intrinsics.scaled(320, 240)
    with SimulatedCell(cell) as sim:
        sim.set_joint_positions(robot.name, robot.observation)
        frame = sim.render(sim.robot_camera_pose(robot.name), K, "cam")
    return cell, robot, frame


def test_leaf_cells_located_on_a_render(render):
    cell, robot, frame = render
    for comp in cell.components:
        if comp.label not in ("leaf_cell", "service_plug", "busbar"):
            continue
        mask = frame.segmentation == frame.labels.index(comp.id)
        f = fuse_mask(mask, frame.depth, frame.intrinsics, frame.T_world_camera)
        assert f is not None
        err = np.linalg.norm(f.centroid - comp.T_world_part[:3, 3])
        assert err < 0.005, (comp.id, err)
        assert orientation_error_deg(f.T_world_obj, comp.T_world_part, comp.size) < 3.0
        # height from the ring of tray floor around the part
        assert f.extent[2] == pytest.approx(comp.size[2], abs=0.004)
        # long side first
        assert f.extent[0] == pytest.approx(max(comp.size[:2]), abs=0.02)
        # the pose in robot r1's base frame is the same pose
        T_base = f.pose_in(robot.T_world_base)
        np.testing.assert_allclose(robot.T_world_base @ T_base, f.T_world_obj, atol=1e-9)


def test_analytic_box_with_holes_and_flying_pixels():
    K = CameraIntrinsics.d435(320, 240)
    T_cam = look_at_optical((0.15, -0.1, 0.8), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    size = np.array([0.20, 0.08, 0.10])
    T_box, depth, mask = _box_on_floor(K, T_cam, 0.5, (0.02, 0.03, 0.05), size)
    depth = depth.copy()
    rng = np.random.default_rng(0)
    holes = rng.random(depth.shape) < 0.05
    depth[holes] = 0.0  # sensor holes
    depth += rng.normal(0.0, 0.0005, depth.shape) * (depth > 0)
    # a dilated mask reaches onto the floor: the erosion and edge rejection must cope
    from scipy import ndimage

    sloppy = ndimage.binary_dilation(mask, iterations=1)
    f = fuse_mask(sloppy, depth, K, T_cam, FusionConfig(plane_inlier_m=0.004))
    assert f is not None
    assert np.linalg.norm(f.centroid - T_box[:3, 3]) < 0.005
    assert orientation_error_deg(f.T_world_obj, T_box, size) < 3.0
    assert f.extent[2] == pytest.approx(0.10, abs=0.005)
    assert f.T_world_obj[:3, 2] @ np.array([0, 0, 1.0]) > 0.99  # top-face normal, up


@pytest.mark.parametrize("tilt_deg", [0.0, 35.0, 50.0])
def test_view_cos_is_the_incidence_on_the_top_face(tilt_deg):
    """A 20 x 12 cm top face seen from 0.8 m, straight down and tilted: `view_cos` is the
    cosine between the face normal and the ray to the camera at the face centre."""
    K = CameraIntrinsics.d435(320, 240)
    t = np.radians(tilt_deg)
    centre = np.array([0.0, 0.0, 0.02])
    eye = centre + 0.8 * np.array([np.sin(t), 0.0, np.cos(t)])
    T_cam = look_at_optical(eye, centre, (0.0, 1.0, 0.0) if tilt_deg == 0 else (0.0, 0.0, 1.0))
    _, depth, mask = _box_on_floor(K, T_cam, 0.3, centre, (0.20, 0.12, 0.04))
    f = fuse_mask(mask, depth, K, T_cam, FusionConfig(plane_inlier_m=0.004))
    assert f is not None and f.T_world_obj[2, 2] > 0.99  # the top face was fitted
    ray = eye - f.face_center
    expected = abs(ray[2]) / np.linalg.norm(ray)
    assert f.view_cos == pytest.approx(expected, abs=0.01)
    assert f.view_cos == pytest.approx(np.cos(t), abs=0.05)


def test_too_few_points_gives_none():
    K = CameraIntrinsics.d435(64, 48)
    depth = np.zeros((48, 64))
    mask = np.zeros((48, 64), dtype=bool)
    mask[10:20, 10:20] = True
    assert fuse_mask(mask, depth, K, np.eye(4)) is None
    with pytest.raises(ValueError):
        fuse_mask(mask[:10], depth, K, np.eye(4))


def test_orientation_error_symmetries():
    size = (0.3, 0.1, 0.05)
    T = pose((0, 0, 0), (0, 0, 0.3))
    assert orientation_error_deg(T, T, size) == pytest.approx(0.0, abs=1e-6)
    flipped = T.copy()
    flipped[:3, :3] = T[:3, :3] @ _rotz(np.pi)  # a half turn about the normal: same box
    assert orientation_error_deg(flipped, T, size) == pytest.approx(0.0, abs=1e-6)
    turned = T.copy()
    turned[:3, :3] = T[:3, :3] @ _rotz(np.radians(10.0))
    assert orientation_error_deg(turned, T, size) == pytest.approx(10.0, abs=1e-6)
    # a square face: yaw does not count, only the normal
    assert orientation_error_deg(turned, T, (0.1, 0.1, 0.05)) == pytest.approx(0.0, abs=1e-6)


def test_a_tall_box_under_d435_noise_is_located_once_the_band_knows_the_sensor():
    """A 70 x 50 x 60 mm box (the service plug's size) seen obliquely from 0.9 m, under the
    D435 noise model: with the 4 mm inlier band of exact depth the top face's refit keeps too
    few points and the centre drifts; with the band widened to 2.5 RMS at the mask's depth
    (the sensor's data sheet, `FusionConfig.depth_sigma`) it stays within a few mm. Without
    noise, a sensor model of zero RMS changes nothing, to the bit."""
    from takeapart.sim.depth_noise import DepthNoise

    K = CameraIntrinsics.d435(640, 480)
    T_cam = look_at_optical((0.3, -0.2, 0.85), (0.0, 0.0, 0.03), (0.0, 0.0, 1.0))
    size = np.array([0.07, 0.05, 0.06])
    T_box, depth, mask = _box_on_floor(K, T_cam, 0.3, (0.0, 0.0, 0.03), size)
    model = DepthNoise.d435()
    exact = fuse_mask(mask, depth, K, T_cam)
    zero = fuse_mask(mask, depth, K, T_cam, FusionConfig(depth_sigma=lambda z: 0.0))
    np.testing.assert_array_equal(exact.T_world_obj, zero.T_world_obj)
    rng = np.random.default_rng(2)
    err = {"4 mm": [], "sensor": []}
    for _ in range(12):
        noisy = model.apply(depth, rng, None, K)
        for name, cfg in (("4 mm", FusionConfig()),
                          ("sensor", FusionConfig(depth_sigma=model.depth_rms_m))):
            f = fuse_mask(mask, noisy, K, T_cam, cfg)
            err[name].append(np.inf if f is None else
                             1e3 * np.linalg.norm(f.centroid - T_box[:3, 3]))  # fmt: skip
    assert np.median(err["sensor"]) < 5.0
    assert np.median(err["sensor"]) < np.median(err["4 mm"])
