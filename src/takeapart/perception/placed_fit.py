"""Where a part set down really lies: its top face fitted to a depth image near the pose the
loop believes (written here: no library fits a known box's footprint to one depth frame).

The loop believes a part lies where the tool held it at the release (`loop_confirm`). A part
that slipped in the tool lies 1-3 cm and a few degrees off that pose. The placement check
(`placement_check`) still confirms it (most of the expected face is there), but the planning
scenes then hold its box off the part: the occupancy map shows the sliver outside the box as
an unknown obstacle, and the next part's set-down beside it was held for good ("predicted
contact" against that sliver, then an area with no room left).

The fit moves the expected footprint over the image, about the believed pose (shifts within
`shift_m`, turns within `yaw_rad` about the vertical), and keeps the pose that explains the
depth best. A pose is scored by two shares of pixels, each in [0, 1]:

- the face: pixels on the footprint (inset `EDGE_M`) whose depth puts what they see at the
  part's top (between `PRESENT_SHARE` of its height above its bottom and the top plus the
  placement check's tolerance);
- the ring: pixels on a band `RING_M` outside the footprint that see deeper, past the part
  (the floor of the area).

A pixel that sees something higher (an arm in front) counts in neither. A believed pose that
overlaps the part but is shifted loses face pixels on one side and ring pixels on the other.
The search is coarse (1 cm, 5 deg, points 1 cm apart) then fine (2.5 mm, 1.25 deg, points
5 mm apart) about the best coarse pose; a believed pose that explains the image (`PERFECT`)
is kept without one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from takeapart.perception.placement_check import PRESENT_SHARE
from takeapart.runtime.intrinsics import CameraIntrinsics

EDGE_M = 0.005  # the face's points keep this from its edges (an edge pixel mixes both)
RING_M = (0.005, 0.025)  # the band outside the footprint, from its edges
GRID_M = 0.005
PERFECT = 1.98  # a believed pose scoring this explains the image: no search


@dataclass(frozen=True)
class DepthView:
    """One depth frame: metres of z in the optical frame `T_world_camera`."""

    depth: np.ndarray
    intrinsics: CameraIntrinsics
    T_world_camera: np.ndarray


@dataclass(frozen=True)
class PlacedFit:
    T_world_box: np.ndarray  # the best pose found
    score: float  # its score (face share + ring share, 0..2)
    believed_score: float  # the believed pose's
    shift_m: float  # how far the best pose's centre lies from the believed one
    yaw_rad: float  # and how far it is turned about the vertical


def _footprint_points(size: np.ndarray, grow: float, grid: float) -> np.ndarray:
    hx, hy = size[0] / 2 + grow, size[1] / 2 + grow
    xs = np.arange(-hx, hx + 1e-9, grid)
    ys = np.arange(-hy, hy + 1e-9, grid)
    return np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)


def _ring_points(size: np.ndarray, grid: float) -> np.ndarray:
    outer = _footprint_points(size, RING_M[1], grid)
    hx, hy = size[0] / 2 + RING_M[0], size[1] / 2 + RING_M[0]
    return outer[(np.abs(outer[:, 0]) > hx) | (np.abs(outer[:, 1]) > hy)]


class SeenHeights:
    """The world height of what each pixel of a frame sees (NaN: no return); made once per
    frame and shared by the fits of every part that frame shows."""

    def __init__(self, view: DepthView):
        K = view.intrinsics
        d = np.asarray(view.depth, float)
        v, u = np.mgrid[0 : K.height, 0 : K.width]
        rays = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones(u.shape)], -1)
        T = np.asarray(view.T_world_camera, float)
        z = (rays * d[..., None]) @ T[2, :3] + T[2, 3]
        valid = np.isfinite(d) & (d >= K.near) & (d <= K.far)
        self.z = np.where(valid, z, np.nan)
        self.K = K
        self.T_cw = np.linalg.inv(T)

    def at(self, pts: np.ndarray) -> np.ndarray:
        """Seen heights at the distinct pixels the world points fall on (in the image)."""
        p = pts @ self.T_cw[:3, :3].T + self.T_cw[:3, 3]
        K = self.K
        ok = p[:, 2] > K.near
        u = np.rint(K.fx * p[ok, 0] / p[ok, 2] + K.cx).astype(int)
        v = np.rint(K.fy * p[ok, 1] / p[ok, 2] + K.cy).astype(int)
        inside = (u >= 0) & (u < K.width) & (v >= 0) & (v < K.height)
        pix = np.unique(v[inside] * K.width + u[inside])
        return self.z.ravel()[pix]


def fit_placed_pose(
    views: Sequence[DepthView | SeenHeights],
    T_world_box: np.ndarray,
    size: np.ndarray,
    shift_m: float = 0.03,
    yaw_rad: float = np.radians(10.0),
) -> PlacedFit | None:
    """The pose near `T_world_box` (a part lying flat: its box's z axis vertical) whose top
    face the depth views explain best (module docstring); None without a view or a pixel.
    A view given as `SeenHeights` is used as it is (one frame, several parts)."""
    T0 = np.asarray(T_world_box, float)
    size = np.asarray(size, float)
    if not views or abs(T0[2, 2]) < 0.99:
        return None
    seen = [v if isinstance(v, SeenHeights) else SeenHeights(v) for v in views]
    bottom = float(T0[2, 3]) - 0.5 * size[2]
    low = bottom + PRESENT_SHARE * size[2]
    high = bottom + size[2] + max(0.02, 0.5 * size[2])
    points = {g: (_footprint_points(size - 2 * EDGE_M, 0.0, g), _ring_points(size, g))
              for g in (2 * GRID_M, GRID_M)}  # fmt: skip
    top = bottom + size[2]
    yaw0 = float(np.arctan2(T0[1, 0], T0[0, 0]))

    def score(dx: float, dy: float, dyaw: float, grid: float = GRID_M) -> float:
        c, s = np.cos(yaw0 + dyaw), np.sin(yaw0 + dyaw)
        R = np.array([[c, -s], [s, c]])
        centre = T0[:2, 3] + [dx, dy]
        face, ring = points[grid]
        out, n = [], 0
        for local, want in ((face, "part"), (ring, "past")):
            xy = local @ R.T + centre
            pts = np.column_stack([xy, np.full(len(xy), top)])
            z = np.concatenate([h.at(pts) for h in seen])
            z = z[np.isfinite(z) & (z <= high)]  # higher: something in front, no evidence
            n += len(z)
            if len(z) == 0:
                out.append(0.0)
                continue
            hit = (z >= low) if want == "part" else (z < low)
            out.append(float(hit.mean()))
        return sum(out) if n else -1.0

    believed = score(0.0, 0.0, 0.0)
    if believed < 0:
        return None
    if believed >= PERFECT:  # every pixel as the believed pose says: nothing to search
        return PlacedFit(T0.copy(), believed, believed, 0.0, 0.0)
    best = (believed, 0.0, 0.0, 0.0)
    for step, turn, reach, spin, grid in (
        (0.01, np.radians(5.0), shift_m, yaw_rad, 2 * GRID_M),  # on a 1 cm grid of points
        (0.0025, np.radians(1.25), 0.0075, np.radians(3.75), GRID_M),
    ):
        cx, cy, cyaw = best[1:]
        best = (score(cx, cy, cyaw, grid), cx, cy, cyaw)
        for dx in np.arange(-reach, reach + 1e-9, step):
            for dy in np.arange(-reach, reach + 1e-9, step):
                if np.hypot(cx + dx, cy + dy) > shift_m + 1e-9:
                    continue
                for dyaw in np.arange(-spin, spin + 1e-9, turn):
                    if abs(cyaw + dyaw) > yaw_rad + 1e-9:
                        continue
                    s = score(cx + dx, cy + dy, cyaw + dyaw, grid)
                    # a tie goes to the pose nearer the believed one (an edge not seen
                    # leaves the part free by up to the ring's gap on that side)
                    if s > best[0] + 1e-9 or (s > best[0] - 1e-9 and np.hypot(cx + dx, cy + dy)
                                              < np.hypot(best[1], best[2]) - 1e-9):  # fmt: skip
                        best = (s, cx + dx, cy + dy, cyaw + dyaw)
    s, dx, dy, dyaw = best
    T = T0.copy()
    c, sn = np.cos(dyaw), np.sin(dyaw)
    T[:3, :3] = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]]) @ T0[:3, :3]
    T[:2, 3] += [dx, dy]
    return PlacedFit(T, s, believed, float(np.hypot(dx, dy)), float(dyaw))
