"""The workspace map's box comes from the cell: the built-in cell keeps its old box, and a cell
that puts a drop-off, a part or a robot beyond it is covered."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from takeapart.config.schema import DEFAULT_CELL
from takeapart.perception.workspace import BASE_HALF_M, WorkspaceMap, workspace_bounds
from takeapart.perception_bridge import integrate_fixed_camera
from takeapart.world.cell import Cell
from takeapart.world.sim import SimulatedCell

OLD_BOUNDS = ((-1.05, -0.9, -0.06), (1.05, 0.9, 1.44))
FIXTURES = sorted((Path(__file__).parents[1] / "fixtures" / "cells").glob("*.yaml"))


def _moved_cell(tmp_path) -> Cell:
    """The built-in cell on a table 2.4 m deep, the pack moved 0.8 m along +y (its leaf cells'
    centres at y = 0.92, beyond the old box) and the busbar drop-off at y = -1.0, the fixed camera
    brought nearer."""
    data = yaml.safe_load(Path(DEFAULT_CELL).read_text())
    table = next(b for b in data["static"] if b["name"] == "table")
    table["size"] = [1.40, 2.40, 0.80]
    data["pack"]["pose"] = {"xyz": [0.0, 0.8, 0.0], "yaw": 0.0}
    for r in data["robots"]:
        r.pop("observation", None)  # computed from the moved pack
    next(d for d in data["dropoffs"] if d["label"] == "busbar")["center"] = [-0.5, -1.0, 0.0]
    # the fixed camera moved too (its range is 3 m)
    data["cameras"][0].update(position=[0.0, -0.8, 1.7], look_at=[0.0, 0.6, 0.2])
    path = tmp_path / "moved.yaml"
    path.write_text(yaml.safe_dump(data))
    return Cell.load(path)


def _inside(bounds, p) -> bool:
    lo, hi = (np.asarray(b) for b in bounds)
    return bool(np.all(np.asarray(p)[..., :3] >= lo) and np.all(np.asarray(p)[..., :3] <= hi))


def _covered(cell: Cell, bounds) -> list[str]:
    """What of the cell lies outside `bounds`: component corners, drop-off corners, bases."""
    out = []
    for c in cell.all_components:
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        w = (corners * c.size / 2) @ c.T_world_part[:3, :3].T + c.T_world_part[:3, 3]
        if not _inside(bounds, w):
            out.append(c.id)
    for d in cell.dropoffs.values():
        cs, sn = np.cos(d.yaw), np.sin(d.yaw)
        for sx in (-1, 1):
            for sy in (-1, 1):
                lx, ly = sx * d.size[0] / 2, sy * d.size[1] / 2
                p = d.center + [cs * lx - sn * ly, sn * lx + cs * ly, 0.0]
                if not _inside(bounds, p):
                    out.append(f"dropoff {d.label}")
    for r in cell.robots:
        b = r.T_world_base[:3, 3]
        for sx in (-1, 1):
            for sy in (-1, 1):
                if not _inside(bounds, b + [sx * BASE_HALF_M, sy * BASE_HALF_M, 0.0]):
                    out.append(f"base {r.name}")
    return sorted(set(out))


def test_builtin_cell_keeps_its_box_exactly():
    cell = Cell.load()
    assert workspace_bounds(cell) == OLD_BOUNDS
    wmap = WorkspaceMap(cell)
    assert np.array_equal(wmap.map.bounds[0], OLD_BOUNDS[0])
    assert np.array_equal(wmap.map.bounds[1], OLD_BOUNDS[1])


@pytest.mark.parametrize("path", FIXTURES, ids=lambda p: p.stem)
def test_fixture_cells_are_covered_on_the_voxel_grid(path):
    cell = Cell.load(path)
    bounds = workspace_bounds(cell)
    assert _covered(cell, bounds) == []
    k = np.array(bounds) / 0.03
    assert np.allclose(k, np.round(k), atol=1e-6)  # the grid stays aligned to the world origin


def test_three_robot_cell_covers_the_side_robot():
    cell = Cell.load(next(p for p in FIXTURES if p.stem == "three_robots"))
    r3 = cell.robots[2].T_world_base[:3, 3]
    assert not _inside(OLD_BOUNDS, r3 + [0.0, BASE_HALF_M, 0.0])
    assert _inside(workspace_bounds(cell), r3 + [0.0, BASE_HALF_M, 0.0])


def test_part_and_dropoff_beyond_the_old_box_are_mapped(tmp_path):
    cell = _moved_cell(tmp_path)
    assert _covered(cell, OLD_BOUNDS)  # the old fixed box left them out
    assert _covered(cell, workspace_bounds(cell)) == []
    sim = SimulatedCell(cell)
    try:
        for r in cell.robots:
            sim.set_joint_positions(r.name, r.observation)
        wmap = WorkspaceMap(cell)
        old = WorkspaceMap(cell, bounds=OLD_BOUNDS)
        integrate_fixed_camera(sim, wmap)
        integrate_fixed_camera(sim, old)
    finally:
        sim.close()
    c = cell.component("leaf_cell_2")
    top = c.T_world_part[:3, 3] + [0.0, 0.0, c.size[2] / 2 - 0.005]
    assert top[1] > OLD_BOUNDS[1][1]
    assert wmap.map.is_occupied(top[None])[0]
    assert not old.map.is_occupied(top[None])[0]


def test_table_beyond_every_arm_is_clipped(tmp_path):
    """A table 8 m long is mapped only where an arm reaches (plus the margin)."""
    data = yaml.safe_load(Path(DEFAULT_CELL).read_text())
    next(b for b in data["static"] if b["name"] == "table")["size"] = [8.0, 1.60, 0.80]
    path = tmp_path / "long.yaml"
    path.write_text(yaml.safe_dump(data))
    lo, hi = workspace_bounds(Cell.load(path))
    assert 1.05 < hi[0] < 3.0 and -3.0 < lo[0] < -1.05
