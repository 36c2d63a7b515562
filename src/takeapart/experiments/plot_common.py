"""What every report figure shares: the colours (as in the paper: default = tab:blue, gmm =
tab:orange; robots as in the recording; voxels of both robots' swept volumes red), the
resolution and the atomic PNG writer (`takeapart.experiments.plots`).
"""

from __future__ import annotations

import io
import os
import zlib
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from takeapart.experiments.tables import PLANNER_LABELS
from takeapart.fileio import atomic_write_bytes

PLANNER_COLORS = {"default": "tab:blue", "gmm": "tab:orange"}
# a robot's colour: the recording's (by the cell's robot order), else one of these by name
ROBOT_PALETTE = ((0.20, 0.45, 0.85), (0.90, 0.45, 0.15), (0.3, 0.7, 0.3), (0.55, 0.35, 0.7),
                 (0.55, 0.4, 0.3))  # fmt: skip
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
    # a stable choice (str hash() changes from process to process)
    return ROBOT_PALETTE[zlib.crc32(name.encode()) % len(ROBOT_PALETTE)]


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


def _equal_3d(ax, lo, hi) -> None:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    mid = (lo + hi) / 2
    half = max(float((hi - lo).max()) / 2, 0.05) * 1.05
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_box_aspect((1, 1, 1))
