"""Grasp geometry of box-shaped parts: pure numpy, no simulator and no planner.

Shared by the planning queries (`takeapart.planning.queries`), the closed loop, the cell's
self-checks and the demonstration generator, so it lives below all of them: importing it
loads neither pybullet nor a planning library.
"""

from __future__ import annotations

import numpy as np

# what closing the tool does to the part, as the gripper's maker would state it: it draws the
# part this far off its support and onto the tool (the simulated gripper does so; the loop
# expects the held part there)
GRASP_CLEARANCE_M = 0.015
FINGER_STANDOFF_M = 0.012  # a finger gripper's TCP above the part's top face when it closes


def top_down_grasp(T_world_part: np.ndarray, size: np.ndarray) -> np.ndarray:
    """TCP pose on the top face of a box-shaped part, tool z pointing down, fingers across
    the part's long side."""
    T = np.eye(4)
    x = T_world_part[:3, 0] if size[0] >= size[1] else T_world_part[:3, 1]
    z = np.array([0.0, 0.0, -1.0])
    x = x - np.dot(x, z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T[:3, 0], T[:3, 1], T[:3, 2] = x, y, z
    T[:3, 3] = T_world_part[:3, 3] + np.array([0.0, 0.0, size[2] / 2])
    return T
