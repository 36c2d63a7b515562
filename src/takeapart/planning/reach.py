"""How far the arm moves: the reach bounds R_j of its joints (the distance from joint j's
axis of any point beyond it: links, tool, held part) and paths densified by the displacement
bound B(dq) = sum_j R_j |dq_j| they give (the argument is in `takeapart.planning.validity`).
"""

from __future__ import annotations

import numpy as np

from takeapart.planning.sphere_scene import SphereScene


def joint_reach_bounds(scene: SphereScene) -> np.ndarray:
    """R_j (6,): an upper bound of the distance from joint j's axis of any point of the arm
    beyond it (links, tool, held part), in metres (`takeapart.planning.validity`'s docstring)."""
    arm = scene.own
    params = arm.robot.params
    g = arm.robot.geometry
    off = np.hypot(np.asarray(params.d, float), np.asarray(params.a, float))  # DH offsets
    a = np.abs(np.asarray(params.a, float))

    def axis_to_origin(j: int, link: int) -> float:
        """Bound on the distance from joint j's axis (1-based) to link `link`'s frame origin
        (link k >= 1 sits at DH frame k-1, the tool link at DH frame 6)."""
        last = link - 1 if link <= 6 else 6  # DH frame index of the link's origin
        if last <= j - 1:
            return 0.0
        return float(a[j - 1] + off[j:last].sum())

    ext = np.maximum(np.linalg.norm(g.a_local, axis=1), np.linalg.norm(g.b_local, axis=1))
    ext = ext + g.radii
    held_ext = 0.0
    if arm.held_local is not None:
        held_ext = float((np.linalg.norm(arm.held_local, axis=1) + arm.held_radii).max())
    R = np.zeros(6)
    for j in range(1, 7):
        best = 0.0
        for k, link in enumerate(g.link_index):
            if link >= j:
                best = max(best, axis_to_origin(j, int(link)) + float(ext[k]))
        if held_ext > 0.0:
            best = max(best, axis_to_origin(j, 7) + held_ext)
        R[j - 1] = best
    return R


def densify(path: np.ndarray, R: np.ndarray, step_m: float) -> np.ndarray:
    """Waypoints (n, 6) interpolated so that no point of the arm moves more than `step_m`
    between consecutive states (bound B from the reach bounds R)."""
    path = np.atleast_2d(np.asarray(path, dtype=float))
    if len(path) < 2:
        return path.copy()
    seg = np.abs(np.diff(path, axis=0)) @ R
    n = np.maximum(1, np.ceil(seg / step_m).astype(int))
    out = [path[:1]]
    for i, k in enumerate(n):
        s = (np.arange(1, k + 1) / k)[:, None]
        out.append(path[i] + s * (path[i + 1] - path[i]))
    return np.concatenate(out)
