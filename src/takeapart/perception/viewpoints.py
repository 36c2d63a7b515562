"""Alternative viewpoints for a robot's eye-in-hand camera: where to look from when a part of
the cell model has not been seen (occluded, outside the image, cut by the image's edge) from
the observation pose.

Every alternative looks at the same point as the observation pose: the intersection of the
observation camera's optical axis with the table plane z = 0 (or a point given by the caller,
such as the pack's origin). The camera is carried around that point on a sphere, which keeps
the point on the optical axis:

- "yaw": the camera pose rotated about the vertical through the point (+-25 deg, +-50 deg by
  default), the view of the same scene from another side;
- "tilt": the camera pose rotated about the horizontal axis through the point that is
  perpendicular to the viewing direction (+-15 deg by default), a steeper or a flatter view.

A candidate is kept only if the arm reaches it: an IK solution (nearest the observation
configuration) within the joint limits that the caller's validity check accepts (collision-free
in the robot's planning scene, with the loop's margin). Pure kinematics: no simulator.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from takeapart.world.cell import CellRobot

YAWS_DEG = (25.0, -25.0, 50.0, -50.0)
TILTS_DEG = (15.0, -15.0)


@dataclass(frozen=True)
class Viewpoint:
    """One reachable camera pose: its name (the rotation that made it), T_world_camera
    (optical frame), the joint configuration that puts the camera there."""

    name: str
    T_world_camera: np.ndarray
    q: np.ndarray


def axis_hit(T_world_camera: np.ndarray, plane_z: float = 0.0) -> np.ndarray:
    """Where the camera's optical axis (its z axis) meets the plane z = `plane_z`."""
    p, z = T_world_camera[:3, 3], T_world_camera[:3, 2]
    if z[2] > -1e-6:
        raise ValueError("the camera does not look down at the plane")
    s = (plane_z - p[2]) / z[2]
    return p + s * z


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def aimed_at(T_world_camera: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The camera pose turned about its own centre, by the least rotation, until its optical
    axis passes through `target` (a part lost away from where the observation pose looks)."""
    T = np.asarray(T_world_camera, float)
    z_old = T[:3, 2]
    z_new = np.asarray(target, float) - T[:3, 3]
    z_new = z_new / np.linalg.norm(z_new)
    axis = np.cross(z_old, z_new)
    s, c = np.linalg.norm(axis), float(np.dot(z_old, z_new))
    out = T.copy()
    if s > 1e-9:
        out[:3, :3] = _rotation(axis, float(np.arctan2(s, c))) @ T[:3, :3]
    return out


def _about(T: np.ndarray, point: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The pose T rotated by R about an axis through `point` (a rigid motion of the camera)."""
    out = np.eye(4)
    out[:3, :3] = R @ T[:3, :3]
    out[:3, 3] = point + R @ (T[:3, 3] - point)
    return out


def candidate_poses(
    T_obs: np.ndarray,
    target: np.ndarray,
    yaws_deg: Sequence[float] = YAWS_DEG,
    tilts_deg: Sequence[float] = TILTS_DEG,
) -> list[tuple[str, np.ndarray]]:
    """(name, T_world_camera) of the alternatives around `target`, in the order given."""
    target = np.asarray(target, float)
    out = [(f"yaw{a:+.0f}", _about(T_obs, target, _rotation([0, 0, 1], np.radians(a))))
           for a in yaws_deg]  # fmt: skip
    # the tilt axis: horizontal, across the viewing direction (the camera's x axis when it
    # looks straight down)
    d = T_obs[:3, 3] - target
    horiz = np.array([d[0], d[1], 0.0])
    if np.linalg.norm(horiz) < 1e-6:
        horiz = np.array([T_obs[0, 1], T_obs[1, 1], 0.0])  # the image's vertical
    axis = np.cross([0.0, 0.0, 1.0], horiz)
    if np.linalg.norm(axis) > 1e-9:
        out += [(f"tilt{a:+.0f}", _about(T_obs, target, _rotation(axis, np.radians(a))))
                for a in tilts_deg]  # fmt: skip
    return out


def viewpoints(
    robot: CellRobot,
    valid: Callable[[np.ndarray], bool],
    target: np.ndarray | None = None,
    yaws_deg: Sequence[float] = YAWS_DEG,
    tilts_deg: Sequence[float] = TILTS_DEG,
    aim: bool = False,
) -> list[Viewpoint]:
    """The reachable alternatives to `robot`'s observation pose (none for a robot without an
    eye-in-hand camera or an observation pose). `valid(q)` is the caller's scene check. With
    `aim`, the observation pose is first turned to look at `target` (`aimed_at`: "aim"),
    and the alternatives are carried about it from there."""
    T_obs = robot.observation_camera_pose
    if robot.camera is None or T_obs is None or robot.observation is None:
        return []
    target = axis_hit(T_obs) if target is None else np.asarray(target, float)
    out = []
    poses = candidate_poses(T_obs, target, yaws_deg, tilts_deg)
    if aim:
        T_obs = aimed_at(T_obs, target)
        poses = [("aim", T_obs), *candidate_poses(T_obs, target, yaws_deg, tilts_deg)]
    for name, T in poses:
        if T[2, 3] <= target[2] + 0.2:  # a camera that would sit at the table
            continue
        q = robot.solve_camera_pose(T, robot.observation)
        if q is None or not robot.kinematics.within_limits(q) or not valid(q):
            continue
        out.append(Viewpoint(name, T, q))
    return out
