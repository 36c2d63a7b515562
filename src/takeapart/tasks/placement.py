"""Drop-off placement: the slots of one drop-off area, planned once for all the parts of its
class, instead of a formula evaluated part by part.

A drop-off area is a rectangle on a support surface (centre, size, yaw). The parts of one class
are set down side by side, never on top of each other, each with its long side along one of
the area's axes. The plan:

- every slot has the footprint of the class's largest part (long x short side, from the sizes
  that perception measured) plus `gap_m` between neighbours, the clearance the straight
  set-down needs (the caller says how much: `planning.sphere_scene.set_down_gap_m`);
  the area's edges need no gap (the area is a marking on the table, not a wall);
- both orientations of the grid are tried (long side along the area's x or y axis); the one
  that holds more parts wins, ties keep x;
- the grid is spread over the whole area (the outer parts flush with its edges, equal
  spacing between), which leaves more than `gap_m` between parts wherever the area allows;
- grid places whose footprint is occupied (a callback, typically the fixed camera's occupancy
  map) are dropped;
- an area that cannot hold the number of parts asked for raises `AreaFull` with the
  measured numbers, before any part is moved.

Pure numpy: no simulator, no planner. Written by hand: no library plans box slots on a table.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

DEFAULT_GAP_M = 0.03  # one occupancy voxel; callers pass the set-down's own (set_down_gap_m)
PROBE_SPACING_M = 0.015  # occupancy probes over a slot's footprint (half a voxel)
PROBE_HEIGHTS_M = (0.02, 0.06)  # above the surface: what stands there, not the table itself

Occupied = Callable[[np.ndarray], np.ndarray]  # (n, 3) world points -> (n,) bool


class AreaFull(ValueError):
    """The area cannot hold the parts of its class side by side."""


@dataclass(frozen=True)
class Slot:
    """One place in an area: where the part's bottom centre goes and the world yaw of the
    part's long side."""

    index: int
    center: np.ndarray  # (3,) world; z is the area's surface
    yaw: float
    footprint: np.ndarray  # (2,) long, short side this slot holds (the gap not included)

    def corners(self) -> np.ndarray:
        """(4, 2) world xy corners of the footprint."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        R = np.array([[c, -s], [s, c]])
        h = self.footprint / 2
        local = np.array([[-h[0], -h[1]], [h[0], -h[1]], [h[0], h[1]], [-h[0], h[1]]])
        return self.center[:2] + local @ R.T


@dataclass(frozen=True)
class SlotPlan:
    label: str
    slots: tuple[Slot, ...]
    capacity: int  # grid places before occupied ones were dropped
    occupied: int  # grid places dropped because something stands there

    def __len__(self) -> int:
        return len(self.slots)

    def slot(self, k: int) -> Slot:
        if not 0 <= k < len(self.slots):
            raise AreaFull(
                f"drop-off '{self.label}': slot {k} asked for, the area holds {len(self.slots)}"
            )
        return self.slots[k]


def footprint_of(sizes: Sequence[np.ndarray]) -> np.ndarray:
    """(long, short) side of the largest footprint among box sizes (each (3,) or (2,))."""
    if not len(sizes):
        raise ValueError("footprint_of: no part sizes")
    a = np.array([np.asarray(s, float)[:2] for s in sizes])
    if not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ValueError(f"footprint_of: part sizes must be positive and finite, got {a.tolist()}")
    return np.array([np.max(a.max(axis=1)), np.max(a.min(axis=1))])


def _grid(extent: float, pitch_part: float, gap: float) -> int:
    """How many parts of `pitch_part` fit along `extent` with `gap` between neighbours."""
    return max(0, int(np.floor((extent + gap) / (pitch_part + gap) + 1e-9)))


def plan_slots(
    label: str,
    center: np.ndarray,
    size: np.ndarray,
    part_sizes: Sequence[np.ndarray],
    count: int | None = None,
    yaw: float = 0.0,
    gap_m: float = DEFAULT_GAP_M,
    occupied: Occupied | None = None,
    usable: Callable[[Slot], bool] | None = None,
) -> SlotPlan:
    """The slots of the area `center` (3,), `size` (2,), `yaw` for parts of `part_sizes`.

    `count` is how many parts the area must hold (default: one per size given); fewer free
    places raise `AreaFull`. `occupied`, when given, drops the places where something
    already stands (probed at `PROBE_HEIGHTS_M` above the surface); `usable`, when given,
    drops the places it says no to (`loop_slots.clear_of_bases`: too near a robot's base)."""
    center = np.asarray(center, float).reshape(3)
    size = np.asarray(size, float).reshape(2)
    need = len(part_sizes) if count is None else int(count)
    if gap_m < 0:
        raise ValueError(f"gap_m must be >= 0, got {gap_m}")
    fp = footprint_of(part_sizes) if len(part_sizes) else np.array([0.0, 0.0])
    if not len(part_sizes):
        return SlotPlan(label, (), 0, 0)
    # orientation 0: the long side along the area's x; 1: along its y
    options = []
    for turn in (0, 1):
        along = fp if turn == 0 else fp[::-1]
        nx, ny = _grid(size[0], along[0], gap_m), _grid(size[1], along[1], gap_m)
        options.append((nx * ny, -turn, turn, nx, ny))
    _, _, turn, nx, ny = max(options)
    along = fp if turn == 0 else fp[::-1]
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s], [s, c]])
    part_yaw = float(np.arctan2(np.sin(yaw + turn * np.pi / 2), np.cos(yaw + turn * np.pi / 2)))
    slots: list[Slot] = []
    n_occupied = n_unusable = 0
    for iy in range(ny):
        for ix in range(nx):
            local = np.array(
                [_spread(size[0], along[0], nx, ix), _spread(size[1], along[1], ny, iy)]
            )
            xy = center[:2] + R @ local
            slot = Slot(len(slots), np.array([xy[0], xy[1], center[2]]), part_yaw, fp.copy())
            if occupied is not None and bool(np.any(occupied(_probes(slot)))):
                n_occupied += 1
                continue
            if usable is not None and not usable(slot):
                n_unusable += 1
                continue
            slots.append(slot)
    if len(slots) < need:
        what = f"{fp[0]:.3f} x {fp[1]:.3f} m"
        busy = f", {n_occupied} of them occupied" if n_occupied else ""
        busy += f", {n_unusable} of them too near a robot's base" if n_unusable else ""
        raise AreaFull(
            f"drop-off '{label}' ({size[0]:.2f} x {size[1]:.2f} m) holds {nx * ny} parts of "
            f"{what} side by side with {gap_m:.3f} m between them{busy}; {need} must go there"
        )
    return SlotPlan(label, tuple(slots), nx * ny, n_occupied)


def _spread(extent: float, part: float, n: int, i: int) -> float:
    """Centre of the i-th of n parts along an axis: the outer parts flush with the area's
    edges, equal spacing between (at least the gap, by `_grid`)."""
    if n == 1:
        return 0.0
    return -extent / 2 + part / 2 + i * (extent - part) / (n - 1)


def _probes(slot: Slot) -> np.ndarray:
    """World points over a slot's footprint at the probe heights."""
    h = slot.footprint / 2
    us = np.arange(-h[0], h[0] + 1e-9, PROBE_SPACING_M)
    vs = np.arange(-h[1], h[1] + 1e-9, PROBE_SPACING_M)
    u, v = np.meshgrid(us, vs, indexing="ij")
    c, s = np.cos(slot.yaw), np.sin(slot.yaw)
    x = slot.center[0] + c * u - s * v
    y = slot.center[1] + s * u + c * v
    pts = [
        np.column_stack([x.ravel(), y.ravel(), np.full(x.size, slot.center[2] + z)])
        for z in PROBE_HEIGHTS_M
    ]
    return np.vstack(pts)


def place_yaw(slot_yaw: float, part_yaw_now: float) -> float:
    """The yaw the held part is set down with: the slot's yaw or the slot's yaw + pi (the
    same footprint), whichever is nearer the part's yaw now (less wrist turn)."""
    best = slot_yaw
    for cand in (slot_yaw, slot_yaw + np.pi):
        if abs(_wrap(cand - part_yaw_now)) < abs(_wrap(best - part_yaw_now)):
            best = cand
    return float(_wrap(best))


def _wrap(a: float) -> float:
    return float(np.arctan2(np.sin(a), np.cos(a)))
