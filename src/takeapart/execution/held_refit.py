"""Where does the held part really sit in the tool? A re-fit from what the fixed camera sees.

The held part rides in the planning scenes at the pose the loop expected it in (the detection
at the grasp, relative to the TCP) and is filtered out of the map there. When it shifts in the
tool (a slip), the part of it outside the expected box is no longer filtered: the map shows
occupied voxels right against the held box, the monitor predicts a contact with them, and no
plan can start. Those voxels are the evidence of where the part went. This module finds the
smallest in-plane shift and turn of the expected box (in the TCP frame: the tool's x-y plane
and its z axis, the ways a part slips between fingers or under a suction cup) that covers
them, so the held pose can be corrected and the motion replanned. Written here because no
library does this particular fit; it is a brute-force search over a small grid, which is
exact enough (half a centimetre, two degrees) for a 3 cm map.
"""

from __future__ import annotations

import numpy as np

SHIFTS_M = np.arange(-0.05, 0.05 + 1e-9, 0.005)
YAWS_RAD = np.radians(np.arange(-14.0, 14.0 + 1e-9, 2.0))


def _inside(points: np.ndarray, half: np.ndarray) -> np.ndarray:
    return np.all(np.abs(points) <= half, axis=1)


def refit_held_pose(
    voxels_tcp: np.ndarray,
    size: np.ndarray,
    T_tcp_part: np.ndarray,
    slack: float,
) -> np.ndarray | None:
    """The corrected T_tcp_part: the smallest shift (then turn) about the TCP's z axis of the
    box `size` at `T_tcp_part` whose box, grown by `slack` (a voxel centre lies within half a
    voxel diagonal of the surface it stands for), contains every voxel centre given (TCP
    frame). None when no candidate covers them all (the voxels are something else)."""
    v = np.asarray(voxels_tcp, float).reshape(-1, 3)
    if v.shape[0] == 0:
        return None
    half = 0.5 * np.asarray(size, float) + slack
    T0 = np.asarray(T_tcp_part, float)
    best: tuple[float, np.ndarray] | None = None
    for yaw in YAWS_RAD:
        c, s = np.cos(yaw), np.sin(yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        R_part = R @ T0[:3, :3]
        p_rot = R @ T0[:3, 3]
        for dx in SHIFTS_M:
            for dy in SHIFTS_M:
                cost = float(np.hypot(dx, dy) + 0.05 * abs(yaw))
                if best is not None and cost >= best[0]:
                    continue
                centre = p_rot + [dx, dy, 0.0]
                local = (v - centre) @ R_part  # into the candidate box's frame
                if _inside(local, half).all():
                    T = np.eye(4)
                    T[:3, :3], T[:3, 3] = R_part, centre
                    best = (cost, T)
    return None if best is None else best[1]
