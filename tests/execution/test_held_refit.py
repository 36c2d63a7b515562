"""The held part's pose re-fitted from the map voxels its slip left unfiltered."""

from __future__ import annotations

import numpy as np
import pytest

from takeapart.execution.held_refit import refit_held_pose

SIZE = np.array([0.30, 0.22, 0.035])
VOXEL = 0.03
PADDING = 0.04  # the map's self filter around a held part
SLACK = VOXEL * np.sqrt(3) / 2


def _pose(x, y, yaw, z=-0.0175):
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = [x, y, z]
    return T


def _surface(T, size, step=0.005):
    h = size / 2
    g = [np.arange(-h[i], h[i] + 1e-9, step) for i in range(3)]
    pts = np.array(np.meshgrid(*g, indexing="ij")).reshape(3, -1).T
    on = np.any(np.abs(np.abs(pts) - h) < step / 2, axis=1)
    return pts[on] @ T[:3, :3].T + T[:3, 3]


def _unfiltered_voxels(T_true, T_believed):
    """Voxel centres of the true part's surface that the filter (believed box + padding)
    leaves in the map."""
    pts = _surface(T_true, SIZE)
    keys = np.unique(np.floor(pts / VOXEL).astype(int), axis=0)
    centres = (keys + 0.5) * VOXEL
    local = (centres - T_believed[:3, 3]) @ T_believed[:3, :3]
    kept = ~np.all(np.abs(local) <= SIZE / 2 + PADDING, axis=1)
    return centres[kept]


@pytest.mark.parametrize(
    "dx,dy,yaw_deg", [(0.03, 0.0, 0.0), (0.02, -0.015, 6.0), (-0.025, 0.02, -9.0)]
)
def test_a_slipped_part_is_found_near_where_it_is_and_covers_what_the_map_sees(dx, dy, yaw_deg):
    believed = _pose(0.0, 0.0, 0.0)
    true = _pose(dx, dy, np.radians(yaw_deg))
    vox = _unfiltered_voxels(true, believed)
    assert len(vox) > 0  # the slip is visible in the map
    T = refit_held_pose(vox, SIZE, believed, SLACK)
    assert T is not None
    # every unfiltered voxel is inside the re-fitted box plus the filter's padding now
    local = (vox - T[:3, 3]) @ T[:3, :3]
    assert np.all(np.abs(local) <= SIZE / 2 + PADDING)
    # and the re-fit is near the truth: its corners within one voxel of the true corners
    corners = np.array([[sx, sy, 0.0] for sx in (-1, 1) for sy in (-1, 1)]) * SIZE / 2
    got = corners @ T[:3, :3].T + T[:3, 3]
    want = corners @ true[:3, :3].T + true[:3, 3]
    assert np.max(np.linalg.norm(got - want, axis=1)) < VOXEL


def test_no_voxels_or_something_else_gives_none():
    believed = _pose(0.0, 0.0, 0.0)
    assert refit_held_pose(np.zeros((0, 3)), SIZE, believed, SLACK) is None
    far = np.array([[0.5, 0.0, 0.0]])  # an obstacle half a metre away: no slip explains it
    assert refit_held_pose(far, SIZE, believed, SLACK) is None
