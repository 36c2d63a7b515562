"""The set-down part's pose fitted to a depth image (`perception.placed_fit`), on exact depth
images of a module lying on a floor, seen from 1 m above (fx = 200: 1 cm is 2 pixels)."""

from __future__ import annotations

import numpy as np
import pytest

from takeapart.perception.camera import Box, raycast_depth
from takeapart.perception.placed_fit import DepthView, fit_placed_pose
from takeapart.runtime.intrinsics import CameraIntrinsics
from takeapart.world.transforms import pose

K = CameraIntrinsics(width=200, height=200, fx=200.0, fy=200.0, cx=99.5, cy=99.5, near=0.1, far=3.0)
T_CAM = pose((0.0, 0.0, 1.0), (np.pi, 0.0, 0.0))
SIZE = np.array([0.30, 0.22, 0.035])
FLOOR = Box(pose((0.0, 0.0, -0.05)), np.array([2.0, 2.0, 0.05]))


def _view(T_part: np.ndarray) -> DepthView:
    depth = raycast_depth(K, T_CAM, [FLOOR, Box(T_part, SIZE / 2)])
    return DepthView(depth, K, T_CAM)


@pytest.mark.parametrize("shift,yaw_deg", [((0.018, -0.008), 5.0), ((-0.025, 0.0), -8.0),
                                           ((0.0, 0.0), 0.0)])  # fmt: skip
def test_the_fit_finds_where_the_part_lies_near_the_believed_pose(shift, yaw_deg):
    believed = pose((0.0, 0.0, SIZE[2] / 2))
    true = pose((shift[0], shift[1], SIZE[2] / 2), (0.0, 0.0, np.radians(yaw_deg)))
    fit = fit_placed_pose([_view(true)], believed, SIZE)
    assert fit is not None
    np.testing.assert_allclose(fit.T_world_box[:2, 3], true[:2, 3], atol=0.004)
    assert np.degrees(fit.yaw_rad) == pytest.approx(yaw_deg, abs=1.5)
    assert fit.score >= fit.believed_score
    if shift != (0.0, 0.0):
        assert fit.score > fit.believed_score + 0.05  # the believed pose explains less
    else:
        assert fit.shift_m < 0.003


def test_pixels_that_see_something_in_front_are_no_evidence():
    """An arm over half the part: the fit still finds it from the half it sees (within the
    ring's 5 mm gap along the axis whose other edge is hidden)."""
    true = pose((0.015, 0.01, SIZE[2] / 2))
    arm = Box(pose((-0.1, 0.0, 0.4)), np.array([0.08, 0.3, 0.05]))
    depth = raycast_depth(K, T_CAM, [FLOOR, Box(true, SIZE / 2), arm])
    fit = fit_placed_pose([DepthView(depth, K, T_CAM)], pose((0.0, 0.0, SIZE[2] / 2)), SIZE)
    np.testing.assert_allclose(fit.T_world_box[:2, 3], true[:2, 3], atol=0.006)


def test_no_view_or_a_part_not_lying_flat_gives_no_fit():
    assert fit_placed_pose([], pose((0, 0, 0.02)), SIZE) is None
    on_side = pose((0.0, 0.0, 0.1), (np.pi / 2, 0.0, 0.0))
    assert fit_placed_pose([_view(pose((0, 0, 0.02)))], on_side, SIZE) is None
