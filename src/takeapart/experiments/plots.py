"""The report figures, one function per figure; each writes a PNG (atomically) and returns its
path. Matplotlib's Agg canvas on `Figure` objects: no pyplot state and no global backend
switch, so it works without a display and leaves a caller's own matplotlib set-up alone.

Colours as in the paper: default = tab:blue, gmm = tab:orange; robots keep the colours of
the recording (r1 blue, r2 orange) and voxels of both robots' swept volumes are red.
"""

from __future__ import annotations

import io
import math
import os
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle

from takeapart.experiments.tables import (
    PLANNER_LABELS,
    finite,
    fmt_p,
    metric_label,
    metric_unit,
    metrics_of,
    planners_of,
    welch,
)
from takeapart.fileio import atomic_write_bytes

PLANNER_COLORS = {"default": "tab:blue", "gmm": "tab:orange"}
ROBOT_COLORS = {"r1": (0.20, 0.45, 0.85), "r2": (0.90, 0.45, 0.15)}
OVERLAP_COLOR = "red"
VOXEL_M = 0.03
DPI = 110


def planner_color(p: str) -> str:
    return PLANNER_COLORS.get(p, "tab:green")


def planner_label(p: str) -> str:
    return PLANNER_LABELS.get(p, p)


def robot_color(name: str, recording: dict | None = None):
    for r in (recording or {}).get("robots", []):
        if r.get("name") == name and r.get("color"):
            return tuple(r["color"][:3])
    if name in ROBOT_COLORS:
        return ROBOT_COLORS[name]
    return ("tab:green", "tab:purple", "tab:brown")[hash(name) % 3]


def _save(fig: Figure, path: str | os.PathLike[str]) -> Path:
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    tight = fig.get_layout_engine() is None  # a constrained layout has placed everything
    fig.savefig(buf, format="png", dpi=DPI, bbox_inches="tight" if tight else None)
    return atomic_write_bytes(path, buf.getvalue())


def _empty(ax, text: str = "no data") -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.4")
    ax.set_xticks([])
    ax.set_yticks([])


# -- a run -----------------------------------------------------------------------------------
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


def _equal_3d(ax, lo, hi) -> None:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    mid = (lo + hi) / 2
    half = max(float((hi - lo).max()) / 2, 0.05) * 1.05
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_box_aspect((1, 1, 1))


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
def _boxes(ax, groups: list[list[float]], positions, colors, width=0.6) -> None:
    data = [[v for v in g if finite(v)] for g in groups]
    keep = [k for k, d in enumerate(data) if d]
    if keep:
        bp = ax.boxplot(
            [data[k] for k in keep],
            positions=[positions[k] for k in keep],
            widths=width,
            patch_artist=True,
            showfliers=False,
            medianprops={"color": "black"},
        )
        for k, patch in zip(keep, bp["boxes"], strict=True):
            patch.set_facecolor(colors[k])
            patch.set_alpha(0.55)
    rng = np.random.default_rng(1)
    for k, d in enumerate(data):
        if d:
            jit = rng.uniform(-width / 5, width / 5, len(d))
            ax.scatter(
                positions[k] + jit,
                d,
                s=10,
                color=colors[k],
                edgecolor="black",
                linewidth=0.4,
                zorder=3,
            )


def metric_boxes(compare: dict, path: str | os.PathLike[str]) -> Path:
    """Box plots of every metric per planner (trial values as dots), one subplot a metric."""
    planners = planners_of(compare)
    names = metrics_of(compare)
    units = compare.get("units") or {}
    n = max(len(names), 1)
    ncol = min(4, n)
    nrow = math.ceil(n / ncol)
    fig = Figure(figsize=(3.3 * ncol, 3.0 * nrow + 0.8), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrow, ncol, squeeze=False)).ravel()
    for ax, m in zip(axes, names, strict=False):
        groups = [
            compare["planners"][p].get("metrics", {}).get(m, {}).get("values", []) for p in planners
        ]
        _boxes(ax, groups, list(range(len(planners))), [planner_color(p) for p in planners])
        ax.set_xticks(range(len(planners)), planners)
        ax.set_xlim(-0.6, len(planners) - 0.4)
        unit = metric_unit(m, units)
        ax.set_ylabel(f"{metric_label(m)} ({unit})" if unit else metric_label(m), fontsize=8)
        _, pv = welch(compare, m)
        ax.set_title(f"{metric_label(m)}\nWelch p {fmt_p(pv)}", fontsize=9)
        ax.grid(axis="y", alpha=0.3)
        ax.tick_params(labelsize=8)
    for ax in axes[len(names) :]:
        ax.set_visible(False) if names else _empty(ax)
    fig.legend(
        handles=[
            Patch(color=planner_color(p), alpha=0.6, label=planner_label(p)) for p in planners
        ],
        loc="outside lower center",
        ncol=len(planners) or 1,
        fontsize=9,
    )
    fig.suptitle(
        f"case {compare.get('case', '?')}: every metric per planner, "
        f"{compare.get('trials', '?')} trials"
    )
    return _save(fig, path)


def _band(ax, s, mean, std, color, label, log=False, floor=None) -> None:
    s, mean = np.asarray(s, float), np.asarray(mean, float)
    std = np.asarray(std if std is not None else np.zeros_like(mean), float)
    lo, hi = mean - std, mean + std
    if floor is not None:
        lo = np.maximum(lo, floor)
    ax.fill_between(s, lo, hi, color=color, alpha=0.25, lw=0)
    ax.plot(s, mean, color=color, lw=1.8, label=label)


def deviation_bands(compare: dict, path: str | os.PathLike[str]) -> Path:
    """Case 1 (paper Fig. 7): TCP deviation from the reference over normalised time, mean ±
    std shaded, one panel per robot, both planners."""
    dev = (compare.get("profiles") or {}).get("deviation") or {}
    planners = [p for p in planners_of(compare) if p in dev] + [
        p for p in dev if p not in planners_of(compare)
    ]
    robots = list(dict.fromkeys(r for p in planners for r in dev[p]))
    fig = Figure(figsize=(5.2 * max(len(robots), 1), 4.0))
    axes = np.atleast_1d(fig.subplots(1, max(len(robots), 1), squeeze=False)).ravel()
    for ax, r in zip(axes, robots, strict=False):
        for p in planners:
            prof = dev[p].get(r)
            if not prof:
                continue
            _band(
                ax,
                prof["s"],
                prof["mean"],
                prof.get("std"),
                planner_color(p),
                planner_label(p),
                floor=0.0,
            )
            k = int(np.nanargmax(prof["mean"])) if len(prof["mean"]) else 0
            if len(prof["mean"]):
                ax.plot(prof["s"][k], prof["mean"][k], "v", color=planner_color(p), ms=6)
                ax.annotate(
                    f"peak {prof['mean'][k]:.2f} m",
                    (prof["s"][k], prof["mean"][k]),
                    xytext=(4, 4),
                    textcoords="offset points",
                    fontsize=8,
                    color=planner_color(p),
                )
        ax.axhline(0.0, color="green", ls="--", lw=1.2, label="reference")
        ax.set_xlim(0, 1)
        ax.set_xlabel("normalised time s (0 = start, 1 = goal)")
        ax.set_ylabel("TCP deviation from reference (m)")
        ax.set_title(f"{r}: deviation, mean ± std")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    if not robots:
        _empty(axes[0], "no deviation profiles")
    fig.tight_layout()
    return _save(fig, path)


def experiment_boxes(
    compare: dict, path: str | os.PathLike[str], keys: tuple[str, ...] = ("time_s", "path_length_m")
) -> Path:
    """Case 2 (paper Fig. 8): box plots of time and path length per experiment, per planner."""
    planners = planners_of(compare)
    units = compare.get("units") or {}
    exps = sorted(
        {
            t["experiment"]
            for p in planners
            for t in compare["planners"][p].get("trials", [])
            if "experiment" in t
        }
    )
    fig = Figure(figsize=(5.5 * len(keys), 4.4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(keys), squeeze=False)).ravel()
    w = 0.8 / max(len(planners), 1)
    for ax, key in zip(axes, keys, strict=True):
        groups, pos, cols = [], [], []
        for ei, e in enumerate(exps):
            for pi, p in enumerate(planners):
                groups.append(
                    [
                        t.get(key)
                        for t in compare["planners"][p].get("trials", [])
                        if t.get("experiment") == e
                    ]
                )
                pos.append(ei + (pi - (len(planners) - 1) / 2) * w)
                cols.append(planner_color(p))
        _boxes(ax, groups, pos, cols, width=w * 0.85)
        ax.set_xticks(range(len(exps)), [f"exp {int(e) + 1}" for e in exps])
        unit = metric_unit(key, units)
        ax.set_ylabel(f"{metric_label(key)} ({unit})" if unit else metric_label(key))
        ax.set_xlabel("experiment (each repeated; dots = repeats)")
        ax.set_title(f"{metric_label(key)} per experiment")
        ax.grid(axis="y", alpha=0.3)
        if not exps:
            _empty(ax)
    fig.legend(
        handles=[
            Patch(color=planner_color(p), alpha=0.6, label=planner_label(p)) for p in planners
        ],
        fontsize=8,
        loc="outside lower center",
        ncol=len(planners) or 1,
    )
    return _save(fig, path)


def condition_profiles(compare: dict, path: str | os.PathLike[str]) -> Path:
    """Case 2 (paper Fig. 9): the condition number λmax/λmin of J Jᵀ over normalised time,
    mean ± std band (log y) and the example trajectory's profile, one panel per planner."""
    cond = (compare.get("profiles") or {}).get("condition") or {}
    planners = [p for p in planners_of(compare) if p in cond] + [
        p for p in cond if p not in planners_of(compare)
    ]
    fig = Figure(figsize=(5.2 * max(len(planners), 1), 4.0))
    axes = np.atleast_1d(fig.subplots(1, max(len(planners), 1), squeeze=False, sharey=True)).ravel()
    for ax, p in zip(axes, planners, strict=False):
        prof = cond[p]
        c = planner_color(p)
        _band(ax, prof["s"], prof["mean"], prof.get("std"), c, "mean ± std", floor=1.0)
        if prof.get("example"):
            ax.plot(
                prof["s"],
                prof["example"],
                color="black",
                lw=1.0,
                ls="--",
                label="example trajectory",
            )
        ax.set_yscale("log")
        ax.set_xlim(0, 1)
        ax.set_xlabel("normalised time s")
        ax.set_ylabel("condition number λmax/λmin of J Jᵀ (log)")
        ax.set_title(planner_label(p))
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    if not planners:
        _empty(axes[0], "no condition profiles")
    fig.tight_layout()
    return _save(fig, path)


def object_compare_bars(compare: dict, path: str | os.PathLike[str]) -> Path:
    """Case 3 (Table II as bars): per-object mean ± std time and path length, both planners."""
    objs = compare.get("objects") or {}
    planners = [p for p in planners_of(compare) if p in objs]
    ids: list[str] = []
    robot_of: dict[str, str] = {}
    for p in planners:
        for i, o in objs[p].items():
            robot_of.setdefault(i, str(o.get("robot", "")))
            if i not in ids:
                ids.append(i)
    ids.sort(key=lambda i: (robot_of[i], i))
    fig = Figure(figsize=(11, 4.6), layout="constrained")
    axes = fig.subplots(1, 2)
    w = 0.8 / max(len(planners), 1)
    for ax, key, ylabel in (
        (axes[0], "time_s", "time per object (s)"),
        (axes[1], "path_length_m", "TCP path length (m)"),
    ):
        for pi, p in enumerate(planners):
            xs, ms, ss = [], [], []
            for k, i in enumerate(ids):
                st = (objs[p].get(i) or {}).get(key) or {}
                if finite(st.get("mean")):
                    xs.append(k + (pi - (len(planners) - 1) / 2) * w)
                    ms.append(float(st["mean"]))
                    ss.append(float(st["std"]) if finite(st.get("std")) else 0.0)
            ax.bar(
                xs,
                ms,
                w * 0.95,
                yerr=ss,
                capsize=3,
                color=planner_color(p),
                label=planner_label(p),
                alpha=0.85,
            )
        ax.set_xticks(range(len(ids)), [f"{i}\n({robot_of[i]})" for i in ids], fontsize=8)
        ax.set_ylabel(ylabel)
        ax.set_ylim(bottom=0)
        ax.margins(y=0.1)
        ax.grid(axis="y", alpha=0.3)
        ax.set_axisbelow(True)
        if not ids:
            _empty(ax)
    axes[0].set_title("time per object, mean ± std")
    axes[1].set_title("TCP path length per object, mean ± std")
    if planners:
        fig.legend(
            fontsize=8,
            loc="outside lower center",
            ncol=len(planners),
            handles=[Patch(color=planner_color(p), label=planner_label(p)) for p in planners],
        )
    return _save(fig, path)
