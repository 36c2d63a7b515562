"""What varies between real trials of the same job: where each part lies in its fixture.

A real pack is put into its fixture by hand or by a conveyor, so each part lies within the
fixture's tolerance of its nominal pose: a few millimetres in the plane and a few degrees of
yaw. `vary_parts` draws such a pose for every enabled part from a generator (a trial's
seed), and `varied_world` builds the simulated world with the parts there. Only the world
moves: the cell model (what the cell file says, the loop's `cell`) keeps the nominal poses,
so the loop learns the real ones through its cameras, as on a real cell.

A draw that would make a part overlap another part or a static body (the tray's walls) is
drawn again for that part (at most `MAX_REDRAWS` times; then the part stays where it is and
the record says so), so the world starts without contacts.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass

import numpy as np

from takeapart.world.cell import Box, Cell, Component

MAX_REDRAWS = 20
TOUCH_M = 0.001  # boxes are shrunk by this before the overlap test (resting contact is fine)


@dataclass(frozen=True)
class PartTolerance:
    """The fixture tolerance: each part's centre within +-xy_m in x and y (uniform), its
    yaw within +-yaw_deg about the world's vertical (uniform)."""

    xy_m: float = 0.003
    yaw_deg: float = 2.0

    def to_dict(self) -> dict:
        return {"xy_mm": 1000 * self.xy_m, "yaw_deg": self.yaw_deg}


def _corners(b: Box, shrink: float) -> np.ndarray:
    h = np.maximum(np.asarray(b.size, float) / 2 - shrink, 0.0)
    s = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    return (b.T_world_box[:3, :3] @ (s * h).T).T + b.T_world_box[:3, 3]


def boxes_overlap(a: Box, b: Box, shrink: float = TOUCH_M) -> bool:
    """Whether two oriented boxes, each shrunk by `shrink`, intersect (separating axis test
    on the 15 axes of two boxes)."""
    ca, cb = _corners(a, shrink), _corners(b, shrink)
    Ra, Rb = a.T_world_box[:3, :3], b.T_world_box[:3, :3]
    axes = [Ra[:, i] for i in range(3)] + [Rb[:, i] for i in range(3)]
    axes += [np.cross(Ra[:, i], Rb[:, j]) for i in range(3) for j in range(3)]
    for ax in axes:
        n = np.linalg.norm(ax)
        if n < 1e-9:
            continue
        pa, pb = ca @ (ax / n), cb @ (ax / n)
        if pa.max() < pb.min() or pb.max() < pa.min():
            return False
    return True


def _turned(T: np.ndarray, dx: float, dy: float, dyaw: float) -> np.ndarray:
    c, s = np.cos(dyaw), np.sin(dyaw)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    out = np.array(T, float)
    out[:3, :3] = Rz @ out[:3, :3]
    out[:3, 3] += [dx, dy, 0.0]
    return out


def vary_parts(
    cell: Cell, rng: np.random.Generator, tol: PartTolerance = PartTolerance()
) -> tuple[list[Component], list[dict]]:
    """Every enabled part at a pose drawn within `tol` of its nominal one (in the cell's
    order, three draws per try: dx, dy, dyaw), and what was drawn: one record per part,
    {id, dx_mm, dy_mm, dyaw_deg, redraws}."""
    static = [b for b in cell.static if not b.mount_for]
    placed: list[Component] = []
    record = []
    for c in cell.components:
        chosen, redraws = c, 0
        others = [p.as_box() for p in placed]
        others += [o.as_box() for o in cell.components[len(placed) + 1 :]] + static
        while True:
            dx, dy = rng.uniform(-tol.xy_m, tol.xy_m, 2)
            dyaw = float(np.deg2rad(rng.uniform(-tol.yaw_deg, tol.yaw_deg)))
            cand = dataclasses.replace(c, T_world_part=_turned(c.T_world_part, dx, dy, dyaw))
            if not any(boxes_overlap(cand.as_box(), o) for o in others):
                chosen = cand
                break
            if redraws == MAX_REDRAWS:  # no room within the tolerance: nominal
                dx = dy = dyaw = 0.0
                break
            redraws += 1
        placed.append(chosen)
        record.append({
            "id": c.id, "dx_mm": 1000 * float(dx), "dy_mm": 1000 * float(dy),
            "dyaw_deg": float(np.rad2deg(dyaw)), "redraws": redraws,
        })  # fmt: skip
    return placed, record


def varied_world(cell: Cell, rng: np.random.Generator, tol: PartTolerance = PartTolerance()):
    """(a `SimulatedCell` with the parts at poses drawn within `tol`, the draw's record).
    The cell given is not changed: the loop's model keeps the nominal poses."""
    from takeapart.world.sim import SimulatedCell

    parts, record = vary_parts(cell, rng, tol)
    world = copy.copy(cell)
    by_id = {p.id: p for p in parts}
    world.all_components = [by_id.get(c.id, c) for c in cell.all_components]
    world.components = [by_id[c.id] for c in cell.components]
    return SimulatedCell(world), record
