"""Alternative viewpoints (perception.viewpoints): every candidate looks at the same point as
the observation pose, is a rigid rotation of it about that point, and is kept only when the
arm reaches it within its limits and the caller's validity check accepts it."""

from __future__ import annotations

import numpy as np
import pytest

from takeapart.perception.viewpoints import aimed_at, axis_hit, candidate_poses, viewpoints
from takeapart.robots.urdf import FLANGE_LINK
from takeapart.world.cell import Cell


def _off_axis(T: np.ndarray, p: np.ndarray) -> float:
    """Distance of p from the camera's optical axis."""
    d = p - T[:3, 3]
    return float(np.linalg.norm(d - np.dot(d, T[:3, 2]) * T[:3, 2]))


def test_axis_hit_is_on_the_axis_and_the_plane():
    cell = Cell.load()
    for r in cell.robots:
        T = r.observation_camera_pose
        p = axis_hit(T)
        assert abs(p[2]) < 1e-12
        assert _off_axis(T, p) < 1e-9
    T_up = np.eye(4)  # looking along +z: never meets a plane below
    with pytest.raises(ValueError):
        axis_hit(T_up)


def test_candidates_keep_the_look_at_point_and_the_distance():
    cell = Cell.load()
    T = cell.robots[0].observation_camera_pose
    target = axis_hit(T)
    r0 = np.linalg.norm(T[:3, 3] - target)
    names = []
    for name, Tc in candidate_poses(T, target):
        names.append(name)
        assert _off_axis(Tc, target) < 1e-9, name
        assert np.linalg.norm(Tc[:3, 3] - target) == pytest.approx(r0, abs=1e-9)
        np.testing.assert_allclose(Tc[:3, :3] @ Tc[:3, :3].T, np.eye(3), atol=1e-12)
        assert np.linalg.norm(Tc[:3, 3] - T[:3, 3]) > 0.05, name  # another place
    assert names == ["yaw+25", "yaw-25", "yaw+50", "yaw-50", "tilt+15", "tilt-15"]
    # a yaw turns the camera about the vertical: its height stays
    yaw = dict(candidate_poses(T, target))["yaw+50"]
    assert yaw[2, 3] == pytest.approx(T[2, 3], abs=1e-12)


def test_viewpoints_are_reachable_and_filtered_by_the_check():
    cell = Cell.load()
    for r in cell.robots:
        vps = viewpoints(r, lambda q: True)
        assert vps, r.name
        for v in vps:
            assert r.kinematics.within_limits(v.q)
            T_cam = r.kinematics.frame_pose(v.q, FLANGE_LINK) @ r.camera.T_flange_camera
            np.testing.assert_allclose(T_cam, v.T_world_camera, atol=1e-6)
        # the check decides: rejecting every configuration leaves none
        assert viewpoints(r, lambda q: False) == []
        some = {v.name for v in vps[:1]}
        kept = viewpoints(r, lambda q, ok=vps[0].q: bool(np.allclose(q, ok)))
        assert {v.name for v in kept} == some


def test_aimed_at_turns_the_camera_about_its_centre_by_the_least_rotation():
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking straight down from 1 m
    T[:3, 3] = [0.0, 0.0, 1.0]
    target = np.array([0.5, 0.0, 0.0])
    A = aimed_at(T, target)
    np.testing.assert_allclose(A[:3, 3], T[:3, 3])  # the same place
    assert _off_axis(A, target) < 1e-9 and np.dot(target - A[:3, 3], A[:3, 2]) > 0
    np.testing.assert_allclose(A[:3, :3] @ A[:3, :3].T, np.eye(3), atol=1e-12)
    # turned about the axis across the two directions (here y), by atan(0.5 / 1): the image's
    # y axis, along that axis, stays as it was
    np.testing.assert_allclose(A[:3, 1], T[:3, 1], atol=1e-12)
    angle = np.arccos(np.clip(np.dot(A[:3, 2], T[:3, 2]), -1, 1))
    assert angle == pytest.approx(np.arctan2(0.5, 1.0))
    np.testing.assert_allclose(aimed_at(T, [0.0, 0.0, 0.0]), T)  # already looking at it


def test_aimed_viewpoints_look_at_the_point_given():
    cell = Cell.load()
    r = cell.robot("r2")
    target = axis_hit(r.observation_camera_pose) + [0.25, -0.2, 0.0]
    views = viewpoints(r, lambda q: True, target, aim=True)
    assert views and views[0].name == "aim"
    for v in views:
        assert _off_axis(v.T_world_camera, target) < 1e-6, v.name
