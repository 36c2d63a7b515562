"""The report figures, one function per figure; each writes a PNG (atomically) and returns its
path. Matplotlib's Agg canvas on `Figure` objects: no pyplot state and no global backend
switch, so it works without a display and leaves a caller's own matplotlib set-up alone.

Colours as in the paper: default = tab:blue, gmm = tab:orange; robots keep the colours of
the recording (r1 blue, r2 orange) and voxels of both robots' swept volumes are red.

Here the run's figures (objects, TCP paths, swept volumes); `plot_replay` (the replay still)
and `plot_compare` (the comparison's figures) are re-exported, `plot_common` holds the
colours and the writer.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle

from takeapart.experiments.plot_common import (
    OVERLAP_COLOR,
    VOXEL_M,
    _empty,
    _equal_3d,
    _save,
    robot_color,
)
from takeapart.experiments.plot_compare import (
    condition_profiles as condition_profiles,
)
from takeapart.experiments.plot_compare import deviation_bands as deviation_bands
from takeapart.experiments.plot_compare import experiment_boxes as experiment_boxes
from takeapart.experiments.plot_compare import metric_boxes as metric_boxes
from takeapart.experiments.plot_compare import object_compare_bars as object_compare_bars
from takeapart.experiments.plot_replay import frame_index as frame_index
from takeapart.experiments.plot_replay import interesting_time as interesting_time
from takeapart.experiments.plot_replay import replay_still as replay_still
from takeapart.experiments.tables import (
    finite,
)


def object_bars(results: dict, path: str | os.PathLike[str], recording: dict | None = None) -> Path:
    """Per-object time and TCP path length of one run, grouped by robot (Table II's rows)."""
    objs = sorted(results.get("objects", []), key=lambda o: str(o.get("robot")))
    fig = Figure(figsize=(10, 4.6), layout="constrained")
    axes = fig.subplots(1, 2)
    names = [str(o.get("id", "?")) for o in objs]
    x = np.arange(len(objs))
    for ax, key, ylabel in (
        (axes[0], "time_s", "time per object (s)"),
        (axes[1], "path_length_m", "TCP path length (m)"),
    ):
        if not objs:
            _empty(ax)
            continue
        for i, o in enumerate(objs):
            v = o.get(key)
            failed = o.get("status") not in ("done", "completed")
            c = robot_color(str(o.get("robot")), recording)
            if finite(v):
                ax.bar(
                    i,
                    float(v),
                    color=c,
                    edgecolor="black",
                    linewidth=0.6,
                    hatch="//" if failed else None,
                    alpha=0.55 if failed else 0.9,
                )
                ax.annotate(
                    f"{float(v):.1f}",
                    (i, float(v)),
                    ha="center",
                    va="bottom",
                    fontsize=8,
                    xytext=(0, 2),
                    textcoords="offset points",
                )
            else:
                ax.annotate("n/a", (i, 0), ha="center", va="bottom", fontsize=8)
        ax.set_xticks(x, names, rotation=30, ha="right", fontsize=8)
        ax.set_ylabel(ylabel)
        ax.margins(y=0.12)
        ax.grid(axis="y", alpha=0.3)
        ax.set_axisbelow(True)
    robots = list(dict.fromkeys(str(o.get("robot")) for o in objs))
    handles = [Patch(color=robot_color(r, recording), label=r) for r in robots]
    if any(o.get("status") not in ("done", "completed") for o in objs):
        handles.append(Patch(facecolor="white", edgecolor="black", hatch="//", label="not done"))
    if handles:
        fig.legend(handles=handles, fontsize=8, loc="outside lower center", ncol=len(handles))
    axes[0].set_title("time per object")
    axes[1].set_title("TCP path length per object")
    fig.suptitle(
        f"per object, planner {results.get('planner', '?')}, seed {results.get('seed', '?')}"
    )
    return _save(fig, path)


def tcp_paths(recording: dict, path: str | os.PathLike[str]) -> Path:
    """The executed TCP paths per robot: top view (x-y) and side view (x-z)."""
    fig = Figure(figsize=(11, 4.8))
    axes = fig.subplots(1, 2)
    seen: set[str] = set()
    any_path = False
    for p in recording.get("paths", []):
        P = np.asarray(p.get("executed") or [], float).reshape(-1, 3)
        if len(P) == 0:
            continue
        any_path = True
        r = str(p.get("robot"))
        c = robot_color(r, recording)
        lab = r if r not in seen else None
        seen.add(r)
        for ax, (i, j) in zip(axes, ((0, 1), (0, 2)), strict=True):
            ax.plot(P[:, i], P[:, j], color=c, lw=1.3, alpha=0.85, label=lab)
            ax.plot(P[0, i], P[0, j], "o", color=c, ms=4)
            ax.plot(P[-1, i], P[-1, j], "s", color=c, ms=4, mec="black", mew=0.5)
    for s in recording.get("static", []):  # the table top and tray outline, for orientation
        size = np.asarray(s.get("size", [0, 0, 0]), float)
        if size.max() >= 3.0:
            continue
        c = np.asarray(s.get("pose", [0, 0, 0])[:3], float)
        for ax, (i, j) in zip(axes, ((0, 1), (0, 2)), strict=True):
            lo = c[[i, j]] - size[[i, j]] / 2
            ax.add_patch(Rectangle(lo, size[i], size[j], fill=False, ec="0.6", lw=0.6, zorder=0))
    for ax, (a, b), title in zip(
        axes, (("x", "y"), ("x", "z")), ("top view (x-y)", "side view (x-z)"), strict=True
    ):
        ax.set_xlabel(f"{a} (m)")
        ax.set_ylabel(f"{b} (m)")
        ax.set_title(title)
        ax.set_aspect("equal", adjustable="box")
        ax.grid(alpha=0.3)
        if not any_path:
            _empty(ax, "no executed paths")
    if any_path:  # the side view from just under the table top: pedestals only waste room
        zs = np.concatenate(
            [
                np.asarray(p["executed"], float).reshape(-1, 3)[:, 2]
                for p in recording["paths"]
                if p.get("executed")
            ]
        )
        axes[1].set_ylim(min(float(zs.min()), 0.0) - 0.1, float(zs.max()) + 0.1)
    if seen:
        axes[0].legend(title="robot (o start, ■ end)", fontsize=8, title_fontsize=8)
    fig.suptitle("executed TCP paths")
    return _save(fig, path)


def voxel_keys(centers: np.ndarray, voxel: float = VOXEL_M) -> np.ndarray:
    """The grid keys floor(x / h) of voxel centres (the occupancy map's and the swept
    sets' keys; rounding would merge neighbours, since centres sit at (k + 1/2) h)."""
    return np.floor(np.asarray(centers, float).reshape(-1, 3) / voxel).astype(np.int64)


def swept_stats(swept: dict, voxel: float = VOXEL_M) -> dict:
    """V per robot (N·h³), the overlap volume and the overlap voxels' centres."""
    keys = {r: {tuple(k) for k in voxel_keys(c, voxel)} for r, c in swept.items()}
    both: set = set()
    names = list(keys)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            both |= keys[a] & keys[b]
    h3 = voxel**3
    return {
        "volume_m3": {r: len(k) * h3 for r, k in keys.items()},
        "overlap_m3": len(both) * h3,
        "overlap_centers": (np.array(sorted(both), float).reshape(-1, 3) + 0.5) * voxel,
        "keys": keys,
        "both": both,
    }


def swept_volume(
    swept: dict,
    path: str | os.PathLike[str],
    recording: dict | None = None,
    voxel: float = VOXEL_M,
    max_points: int = 15000,
    title: str = "",
) -> Path:
    """3-D scatter of the swept volumes' voxel centres per robot, overlap voxels in red."""
    st = swept_stats(swept, voxel)
    fig = Figure(figsize=(7.5, 6.5))
    ax = fig.add_subplot(projection="3d")
    rng = np.random.default_rng(0)
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for r, c in swept.items():
        keys = voxel_keys(c, voxel)
        mask = np.array([tuple(k) not in st["both"] for k in keys], bool) if len(keys) else []
        P = (keys[mask] + 0.5) * voxel if len(keys) else np.zeros((0, 3))
        if len(P) > max_points:
            P = P[rng.choice(len(P), max_points, replace=False)]
        if len(P):
            lo, hi = np.minimum(lo, P.min(0)), np.maximum(hi, P.max(0))
        ax.scatter(
            P[:, 0],
            P[:, 1],
            P[:, 2],
            s=2,
            color=robot_color(r, recording),
            alpha=0.25,
            depthshade=False,
            label=f"{r}: V = {st['volume_m3'][r]:.3f} m³",
        )
    O = st["overlap_centers"]
    if len(O):
        lo, hi = np.minimum(lo, O.min(0)), np.maximum(hi, O.max(0))
    ax.scatter(
        O[:, 0],
        O[:, 1],
        O[:, 2],
        s=4,
        color=OVERLAP_COLOR,
        alpha=0.9,
        depthshade=False,
        label=f"overlap = {st['overlap_m3']:.3f} m³",
    )
    if np.all(np.isfinite(lo)):
        _equal_3d(ax, lo, hi)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend(fontsize=8, loc="upper left", markerscale=4)
    vols = ", ".join(f"V_{r} = {v:.3f} m³" for r, v in st["volume_m3"].items())
    head = f"{title}: " if title else ""
    ax.set_title(
        f"{head}swept volume ({voxel * 100:.0f} cm voxels)\n{vols}, "
        f"overlap = {st['overlap_m3']:.3f} m³",
        fontsize=10,
    )
    return _save(fig, path)
