"""A still of the replay: the cell, the robots and the parts at one time of a recorded run
(`takeapart.experiments.plots`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from takeapart.experiments.plot_common import (
    _equal_3d,
    _save,
    robot_color,
)

# -- the replay still ------------------------------------------------------------------------
_BOX_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) / 2
_BOX_EDGES = [
    (a, b)
    for a in range(8)
    for b in range(a + 1, 8)
    if np.sum(_BOX_CORNERS[a] != _BOX_CORNERS[b]) == 1
]
_BOX_FACES = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]


def _rot(q) -> np.ndarray:
    from takeapart.world.transforms import matrix_from_quaternion_xyzw

    q = np.asarray(q, float)
    if not np.all(np.isfinite(q)) or np.linalg.norm(q) < 1e-12:
        return np.eye(3)
    return matrix_from_quaternion_xyzw(q)


def _box_corners(size, pose7) -> np.ndarray:
    p = np.asarray(pose7, float)
    return (_BOX_CORNERS * np.asarray(size, float)) @ _rot(p[3:7]).T + p[:3]


def frame_index(recording: dict, t: float) -> int:
    ts = np.asarray(recording.get("t") or [0.0], float)
    return int(np.clip(np.searchsorted(ts, t + 1e-9, side="right") - 1, 0, len(ts) - 1))


def _at(seq, i):
    if not seq:
        return None
    return seq[min(i, len(seq) - 1)]


def replay_still(
    recording: dict, t: float, path: str | os.PathLike[str], elev: float = 28.0, azim: float = -62.0
) -> Path:
    """A 3-D rendering of the recording at time `t` (s): arms as thick segments of their
    capsules in robot colours, static boxes as wireframes, parts as filled boxes, obstacles
    as translucent red boxes, occupied voxels as small grey points, TCP trails so far, the
    latest plan of a running motion dashed, and near pairs within one frame as red lines."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    i = frame_index(recording, t)
    ts = recording.get("t") or [0.0]
    tf = float(ts[i]) if ts else 0.0
    fig = Figure(figsize=(8, 6.8))
    ax = fig.add_subplot(projection="3d")
    pts = []  # what the view must hold; static boxes only widen it in x and y
    static_pts = []
    handles = []
    for r in recording.get("robots", []):
        c = robot_color(r.get("name", ""), recording)
        poses = _at(r.get("poses"), i)
        if poses is None:
            continue
        poses = np.asarray(poses, float)
        for s in r.get("shapes", []):
            L = poses[int(s["link"])]
            R = _rot(L[3:7])
            a = R @ np.asarray(s["a"], float) + L[:3]
            b = R @ np.asarray(s["b"], float) + L[:3]
            lw = max(2.0, float(s.get("r", 0.05)) * 90)
            ax.plot(*np.stack([a, b]).T, color=c, lw=lw, solid_capstyle="round", alpha=0.9)
            pts += [a, b]
        tcp = np.asarray(r.get("tcp") or [], float).reshape(-1, 3)[: i + 1]
        if len(tcp):
            ax.plot(*tcp.T, color=c, lw=1.2, alpha=0.8, ls="-")
            ax.scatter(*tcp[-1], color=c, s=18, edgecolor="black", depthshade=False)
            pts.append(tcp[-1])
        handles.append(Patch(color=c, label=f"{r.get('name')} ({r.get('tool', '')})"))
    for p in recording.get("paths", []):  # the latest plan of each motion running at t
        t_end = p.get("t_end")
        if p.get("t_start", 0.0) <= tf and (t_end is None or tf <= t_end) and p.get("planned"):
            P = np.asarray(p["planned"][-1], float).reshape(-1, 3)
            if len(P):
                ax.plot(
                    *P.T,
                    color=robot_color(p.get("robot", ""), recording),
                    lw=1.0,
                    ls="--",
                    alpha=0.7,
                )
    for s in recording.get("static", []):
        size = np.asarray(s.get("size", [0, 0, 0]), float)
        if size.max() >= 3.0:  # the floor: it would only shrink the view
            continue
        C = _box_corners(size, s.get("pose", [0, 0, 0, 0, 0, 0, 1]))
        for a, b in _BOX_EDGES:
            ax.plot(*C[[a, b]].T, color="0.45", lw=0.6, axlim_clip=True)
        static_pts += [C.min(0), C.max(0)]
    for group, alpha, edge in (("parts", 0.95, "0.2"), ("obstacles", 0.45, "darkred")):
        for o in recording.get(group, []):
            pose = _at(o.get("poses"), i)
            if pose is None:
                continue
            C = _box_corners(o.get("size", [0, 0, 0]), pose)
            col = tuple(o.get("color", (0.7, 0.7, 0.7, 1))[:3])
            ax.add_collection3d(
                Poly3DCollection(
                    [C[f] for f in _BOX_FACES], facecolor=col, edgecolor=edge, lw=0.3, alpha=alpha
                )
            )
            pts.append(C.mean(0))
    if recording.get("obstacles"):
        handles.append(Patch(color="red", alpha=0.45, label="obstacle"))
    maps = [m for m in recording.get("maps", []) if m.get("t", 0.0) <= tf + 1e-9]
    if maps:
        V = np.asarray(maps[-1].get("centers") or [], float).reshape(-1, 3)
        if len(V):
            ax.scatter(*V.T, s=1.5, color="0.5", alpha=0.5, depthshade=False)
            handles.append(Patch(color="0.5", label=f"occupied voxels ({len(V)})"))
    dt = 1.0 / float((recording.get("meta") or {}).get("rate_hz", 25.0) or 25.0)
    near = False
    for e in recording.get("events", []):
        if abs(float(e.get("t", -1e9)) - tf) <= dt and e.get("pairs"):
            for pr in e["pairs"]:
                ab = np.asarray([pr["pa"], pr["pb"]], float)
                ax.plot(*ab.T, color="red", lw=2.0)
                near = True
    if near:
        handles.append(Patch(color="red", label="near pair"))
    if pts or static_pts:
        P = np.asarray(pts + static_pts, float)
        lo, hi = P.min(0), P.max(0)
        if pts:  # from just under the table top: the pedestals below only shrink the arms
            lo[2] = min(float(np.asarray(pts, float)[:, 2].min()), 0.0) - 0.1
        _equal_3d(ax, lo, hi)
    ax.view_init(elev=elev, azim=azim)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    meta = recording.get("meta") or {}
    ax.set_title(
        f"replay at t = {tf:.1f} s (planner {meta.get('planner', '?')}, "
        f"seed {meta.get('seed', '?')})",
        fontsize=10,
    )
    if handles:
        ax.legend(handles=handles, fontsize=8, loc="upper left")
    return _save(fig, path)


def interesting_time(recording: dict) -> float:
    """The time of the first near-collision (else the middle of the recording)."""
    for e in recording.get("events", []):
        if e.get("kind") in ("near_collision", "stop"):
            return float(e.get("t", 0.0))
    ts = recording.get("t") or [0.0]
    return float(ts[len(ts) // 2])


# -- a comparison ----------------------------------------------------------------------------
