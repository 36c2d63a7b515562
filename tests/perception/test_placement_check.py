"""The drop-off confirmation's evidence: the expected top face of a part set down against a
depth image. Analytic cases on a synthetic pinhole image, then the simulated fixed camera."""

from __future__ import annotations

import numpy as np
import pytest

from takeapart.perception.placement_check import top_face_evidence, top_face_points
from takeapart.runtime.intrinsics import CameraIntrinsics
from takeapart.world.transforms import pose

K = CameraIntrinsics(width=200, height=200, fx=200.0, fy=200.0, cx=99.5, cy=99.5, near=0.1, far=3.0)
# a camera 1 m above the origin looking straight down (optical z = world -z)
T_CAM = pose((0.0, 0.0, 1.0), (np.pi, 0.0, 0.0))


def _depth_of_scene(heights: list[tuple[tuple[float, float, float, float], float]]):
    """Depth image of a floor at z = 0 with flat-topped boxes (x0, x1, y0, y1) -> top z."""
    v, u = np.mgrid[0 : K.height, 0 : K.width]
    rays = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u, float)], -1)
    d_world = rays @ T_CAM[:3, :3].T  # direction per unit depth, world frame
    depth = np.full(u.shape, (0.0 - 1.0) / d_world[..., 2])  # the floor
    for (x0, x1, y0, y1), top in heights:
        t = (top - 1.0) / d_world[..., 2]
        x, y = t * d_world[..., 0], t * d_world[..., 1]
        inside = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        depth = np.where(inside & (t < depth), t, depth)
    return depth


SIZE = np.array([0.20, 0.10, 0.04])
T_BOX = pose((0.0, 0.0, 0.02))  # lying on the floor


def test_top_face_points_lie_on_the_inner_part_of_the_top_face():
    pts = top_face_points(T_BOX, SIZE)
    np.testing.assert_allclose(pts[:, 2], 0.04)
    # inset by a fifth of each side (at least 1 cm): |x| <= 0.06, |y| <= 0.03
    assert np.abs(pts[:, 0]).max() <= 0.06 + 1e-9 and np.abs(pts[:, 1]).max() <= 0.03 + 1e-9
    assert len(pts) == 13 * 7  # a 1 cm grid from -0.06 to 0.06 and -0.03 to 0.03


def test_a_part_where_expected_is_present_and_a_missing_one_absent():
    there = _depth_of_scene([((-0.1, 0.1, -0.05, 0.05), 0.04)])
    ev = top_face_evidence(there, K, T_CAM, T_BOX, SIZE)
    assert ev.present > 20 and ev.absent == 0 and ev.verdict() == "present"
    empty = _depth_of_scene([])
    ev = top_face_evidence(empty, K, T_CAM, T_BOX, SIZE)
    assert ev.present == 0 and ev.absent > 20 and ev.verdict() == "absent"


def test_a_part_that_slipped_off_its_place_is_absent():
    shifted = _depth_of_scene([((0.08, 0.28, -0.05, 0.05), 0.04)])  # 18 cm along x
    assert top_face_evidence(shifted, K, T_CAM, T_BOX, SIZE).verdict() == "absent"


def test_something_above_or_no_return_is_no_evidence():
    arm = _depth_of_scene([((-0.3, 0.3, -0.3, 0.3), 0.5)])  # an arm over the place
    ev = top_face_evidence(arm, K, T_CAM, T_BOX, SIZE)
    assert ev.present == ev.absent == 0 and ev.occluded > 0 and ev.verdict() == "unknown"
    holes = np.zeros((K.height, K.width))  # no return at all (beyond range)
    ev = top_face_evidence(holes, K, T_CAM, T_BOX, SIZE)
    assert ev.no_return > 0 and ev.verdict() == "unknown"


def test_a_measured_height_a_little_off_still_confirms():
    there = _depth_of_scene([((-0.1, 0.1, -0.05, 0.05), 0.03)])  # 1 cm lower than expected
    assert top_face_evidence(there, K, T_CAM, T_BOX, SIZE).verdict() == "present"


@pytest.mark.parametrize("label", ["leaf_cell", "busbar", "service_plug"])
def test_the_fixed_camera_confirms_a_part_on_its_dropoff_and_not_beside_it(label):
    from takeapart.world.cell import Cell
    from takeapart.world.sim import SimulatedCell

    cell = Cell.load()
    with SimulatedCell(cell) as sim:
        comp = next(c for c in cell.components if c.label == label)
        d = cell.dropoffs[label]
        T = pose((d.center[0], d.center[1], d.center[2] + comp.size[2] / 2 + 0.015))
        f0 = sim.render_fixed_camera(None, shadow=False)
        assert (
            top_face_evidence(f0.depth, f0.intrinsics, f0.T_world_camera, T, comp.size).verdict()
            == "absent"
        )
        sim.set_body_pose(comp.id, T)
        f = sim.render_fixed_camera(None, shadow=False)
        assert (
            top_face_evidence(f.depth, f.intrinsics, f.T_world_camera, T, comp.size).verdict()
            == "present"
        )


def test_face_in_view_is_geometry_not_what_stands_in_front():
    from takeapart.perception.placement_check import face_in_view

    assert face_in_view(K, T_CAM, T_BOX, SIZE)  # 0.96 m below the camera, in the middle
    # the same face 3.5 m below the camera: beyond its 3 m range, never seen, whatever an
    # arm in front of it would return
    assert not face_in_view(K, pose((0.0, 0.0, 3.5), (np.pi, 0.0, 0.0)), T_BOX, SIZE)
    # out of the field of view: 2 m to the side at 0.96 m depth (the image spans +-0.48 m)
    assert not face_in_view(K, T_CAM, pose((2.0, 0.0, 0.02)), SIZE)
    # half in view at the image's edge: the points that project inside count
    edge = pose((0.48, 0.0, 0.02))
    assert face_in_view(K, T_CAM, edge, SIZE)
    assert not face_in_view(K, T_CAM, edge, SIZE, min_pixels=10_000)


def test_face_pixels_counts_the_distinct_pixels_of_the_face_points_by_hand():
    from takeapart.loop_confirm import LOOK_BELOW_PIXELS
    from takeapart.perception.placement_check import face_pixels

    busbar = np.array([0.14, 0.03, 0.008])
    T = pose((0.0, 0.0, 0.004))
    # inner face: 9 points along 0.14 m (+-0.042 m, 1 cm apart), 2 across 0.03 m (+-0.005 m)
    assert len(top_face_points(T, busbar)) == 18
    # 0.992 m below the camera at fx = 200: 1 cm is 2.0 px, so every point has its own pixel
    assert face_pixels(K, T_CAM, T, busbar) == 18
    # 2.5 m below: 1 cm is 0.8 px, neighbouring points share pixels
    far = pose((0.0, 0.0, 2.5), (np.pi, 0.0, 0.0))
    assert 0 < face_pixels(K, far, T, busbar) < 18
    # a face this small is looked at by the wrist camera too; a module's is not
    assert face_pixels(K, T_CAM, T, busbar) < LOOK_BELOW_PIXELS
    module = np.array([0.22, 0.30, 0.035])
    assert face_pixels(K, T_CAM, pose((0.0, 0.0, 0.0175)), module) >= LOOK_BELOW_PIXELS


def test_resolves_worked_by_hand():
    """present share (Phi(u) - Phi(-l)) / Phi(u), u = max(2 cm, h/2) / sigma, l = 0.6 h /
    sigma, against 0.8. An 8 mm busbar 2.6 m from a D435 (sigma = 2.6^2 x 0.08 / (424 x
    0.05) = 25.5 mm): u = 0.784, l = 0.188, (0.7835 - 0.4254) / 0.7835 = 0.457, not decided;
    a 60 mm plug: u = 1.176, l = 1.411, (0.8802 - 0.0791) / 0.8802 = 0.910, decided; at
    2 mm of noise the busbar gives (1 - 0.0082) / 1 = 0.992; exact depth always decides."""
    from takeapart.perception.placement_check import face_height, present_share, resolves
    from takeapart.sim.depth_noise import DepthNoise

    sigma = float(DepthNoise.d435().depth_rms_m(2.6))
    assert sigma == pytest.approx(0.02551, abs=1e-4)
    assert present_share(0.008, sigma) == pytest.approx(0.457, abs=0.002)
    assert not resolves(0.008, sigma)
    assert present_share(0.060, sigma) == pytest.approx(0.910, abs=0.002)
    assert resolves(0.060, sigma)
    assert present_share(0.008, 0.002) == pytest.approx(0.992, abs=0.001)
    assert resolves(0.008, 0.0) and present_share(0.008, 0.0) == 1.0
    # the height is the box's extent along the axis nearest the vertical
    assert face_height(pose((0, 0, 0), (np.pi / 2, 0, 0)), np.array([0.2, 0.1, 0.04])) == 0.1


@pytest.mark.parametrize(("height", "sigma"), [(0.008, 0.025), (0.04, 0.02), (0.04, 0.008)])
def test_the_present_share_under_noise_is_the_one_resolves_assumes(height, sigma):
    """Monte Carlo: a part there under Gaussian depth noise of RMS sigma (the camera looks
    straight down, so a depth error is a height error) has the present share among the pixels
    with evidence that `present_share` gives."""
    from takeapart.perception.placement_check import present_share

    size = np.array([0.30, 0.20, height])
    T = pose((0.0, 0.0, height / 2))
    there = _depth_of_scene([((-0.15, 0.15, -0.1, 0.1), height)])
    rng = np.random.default_rng(5)
    shares = []
    for _ in range(40):
        ev = top_face_evidence(there + rng.normal(0, sigma, there.shape), K, T_CAM, T, size)
        shares.append(ev.present / ev.with_evidence)
    assert np.mean(shares) == pytest.approx(present_share(height, sigma), abs=0.02)


def test_a_screw_head_is_sampled_densely_enough_for_a_verdict():
    """A 15 x 14 mm head: the 1 cm inset leaves one point, under the MIN_PIXELS a verdict
    needs, so no camera could confirm it. It is sampled 5 x 5 within a fifth of its sides
    instead; a part that gives MIN_PIXELS points the old way keeps them (the busbar: 18)."""
    from takeapart.perception.placement_check import MIN_PIXELS, SMALL_SIDE_POINTS

    head = np.array([0.015, 0.014, 0.008])
    T = pose((0.01, -0.02, 0.004), (0.0, 0.0, 0.3))
    pts = top_face_points(T, head)
    assert len(pts) == SMALL_SIDE_POINTS**2 >= MIN_PIXELS
    local = (pts - T[:3, 3]) @ T[:3, :3]  # in the head's frame
    np.testing.assert_allclose(local[:, 2], 0.004)
    np.testing.assert_allclose(np.abs(local[:, :2]).max(axis=0), 0.6 * head[:2] / 2)
    # a wrist camera 0.22 m above it, looking straight down (fx = 200: 1 mm is 0.9 px)
    T_cam = pose((0.01, -0.02, 0.228), (np.pi, 0.0, 0.0))
    there = _depth_of_scene_under(T_cam, [((-0.0075, 0.0075, -0.0075, 0.0075), 0.008)], T)
    ev = top_face_evidence(there, K, T_cam, T, head)
    assert ev.present >= MIN_PIXELS and ev.verdict() == "present"
    gone = _depth_of_scene_under(T_cam, [], T)
    assert top_face_evidence(gone, K, T_cam, T, head).verdict() == "absent"


def _depth_of_scene_under(T_cam, squares, T_part):
    """Depth image of a camera looking straight down at a floor at z = 0 with flat-topped
    squares around the part's centre ((x0, x1, y0, y1) about it, axis-aligned) -> top z."""
    v, u = np.mgrid[0 : K.height, 0 : K.width]
    rays = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u, float)], -1)
    d_world = rays @ T_cam[:3, :3].T
    h = T_cam[2, 3]
    depth = np.full(u.shape, -h / d_world[..., 2])
    for (x0, x1, y0, y1), top in squares:
        t = (top - h) / d_world[..., 2]
        x = T_cam[0, 3] + t * d_world[..., 0] - T_part[0, 3]
        y = T_cam[1, 3] + t * d_world[..., 1] - T_part[1, 3]
        inside = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        depth = np.where(inside & (t < depth), t, depth)
    return depth
