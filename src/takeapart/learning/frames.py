"""The task frames a TP-GMM is trained and reproduced in: one convention for the demonstration
generator and the planner.

The paper's frames are the start pose f^(s), the goal pose f^(g) and the obstacle pose f^(o),
all in the demonstrating robot's base frame. We keep their positions and give every frame the
base frame's axes (A_p = I): our picks and places approach from above whatever the part's
yaw, so the part's rotation carries no information about the path, while a rotated frame would
rotate the learned corridor with it. The obstacle is the other robot's TCP at the start of the
motion (the point of the other arm a demonstrator watches).
"""

from __future__ import annotations

import numpy as np

FRAME_ORDER = ("start", "goal", "obstacle")


def frame_at(position: np.ndarray) -> np.ndarray:
    """A translation-only frame (4x4) at `position` (3,)."""
    T = np.eye(4)
    T[:3, 3] = np.asarray(position, dtype=float)[:3]
    return T


def task_frames(
    T_base_start: np.ndarray, T_base_goal: np.ndarray, p_base_obstacle: np.ndarray
) -> np.ndarray:
    """(3, 4, 4) frames in FRAME_ORDER, from the start and goal TCP poses and the obstacle's
    position, all in the robot's base frame."""
    return np.stack(
        [
            frame_at(np.asarray(T_base_start)[:3, 3]),
            frame_at(np.asarray(T_base_goal)[:3, 3]),
            frame_at(p_base_obstacle),
        ]
    )
