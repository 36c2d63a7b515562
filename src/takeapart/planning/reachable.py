"""Whether a robot reaches a world point, for the task layer's allocation
(`takeapart.tasks.allocation.RobotCapability.reaches`): a top-down TCP (tool z pointing down)
`height` above the point has an analytic IK solution within the joint limits at one of a few
yaws about the vertical. The task layer knows no kinematics; this is the predicate the loop
and `takeapart tasks` hand it. Answers are cached per point (rounded to 0.1 mm), since the
loop re-plans its tasks after every scan.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from takeapart.world.cell import CellRobot

APPROACH_HEIGHT_M = 0.10
YAWS = 8  # yaws tried about the vertical, evenly spaced over [0, pi): a gripper is symmetric


def top_down_pose(point: np.ndarray, yaw: float, height: float = APPROACH_HEIGHT_M) -> np.ndarray:
    """TCP pose `height` above `point`, tool z down, tool x at `yaw` in the world."""
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, 0] = [c, s, 0.0]
    T[:3, 2] = [0.0, 0.0, -1.0]
    T[:3, 1] = np.cross(T[:3, 2], T[:3, 0])
    T[:3, 3] = np.asarray(point, dtype=float) + [0.0, 0.0, height]
    return T


def reaches_point(robot: CellRobot, point: np.ndarray, height: float = APPROACH_HEIGHT_M) -> bool:
    """True when some top-down TCP `height` above `point` has an IK solution within limits."""
    for yaw in np.arange(YAWS) * (np.pi / YAWS):
        if len(robot.ik.solve_all(top_down_pose(point, float(yaw), height))):
            return True
    return False


def reach_predicate(
    robot: CellRobot, height: float = APPROACH_HEIGHT_M
) -> Callable[[np.ndarray], bool]:
    """`point -> bool` for `robot` (`reaches_point`), cached per point."""
    cache: dict[tuple[int, int, int], bool] = {}

    def reaches(point: np.ndarray) -> bool:
        p = np.asarray(point, dtype=float).reshape(3)
        key = tuple(int(v) for v in np.round(p * 1e4))
        if key not in cache:
            cache[key] = reaches_point(robot, p, height)
        return cache[key]

    return reaches
