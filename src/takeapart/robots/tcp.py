"""The tool centre point along joint samples: its positions and the paper's path length.

The one definition of the TCP path length ("Comparison Metrics": the cumulative Euclidean
distance of the TCP positions): planned paths (densified first, `takeapart.planning.metrics`),
executed motions (the loop) and the case studies (`takeapart.experiments.metrics`) all call
`tcp_path_length`. Pure numpy on the batched forward kinematics: importing it loads no
planner and no simulator.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from takeapart.robots.batch_fk import BatchFK
from takeapart.robots.ur_params import URParameters


class _Tool(Protocol):
    @property
    def T_flange_tcp(self) -> np.ndarray: ...


class ArmWithTool(Protocol):
    """What the TCP needs of a robot (a `takeapart.world.cell.CellRobot` has it)."""

    params: URParameters
    T_world_base: np.ndarray
    tool: _Tool


def tcp_positions(robot: ArmWithTool, Q: np.ndarray, world: bool = True) -> np.ndarray:
    """TCP positions (N, 3) at joint samples Q (N, 6), in the world (or the robot's base
    frame), batched."""
    Q = np.asarray(Q, dtype=float).reshape(-1, 6)
    if len(Q) == 0:
        return np.zeros((0, 3))
    fk = BatchFK(robot.params, robot.T_world_base if world else np.eye(4))
    return (fk.link_poses(Q)[:, 7] @ robot.tool.T_flange_tcp)[:, :3, 3]


def tcp_path_length(robot: ArmWithTool, Q: np.ndarray) -> float:
    """The cumulative Euclidean distance of the TCP positions at the joint samples Q (N, 6);
    0 for fewer than two samples."""
    P = tcp_positions(robot, Q)
    if len(P) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())
