"""The figures of a planner comparison: metrics as box plots, deviation and condition-number
bands, per-experiment boxes and per-object bars (`takeapart.experiments.plots`).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from takeapart.experiments.plot_common import (
    _empty,
    _save,
    planner_color,
    planner_label,
)
from takeapart.experiments.tables import (
    finite,
    fmt_p,
    metric_label,
    metric_unit,
    metrics_of,
    planners_of,
    welch,
)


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
