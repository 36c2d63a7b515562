"""The monitor's map margin is for voxels the plan did not know (`CollisionMonitor.remember_map`):
a voxel 4 cm from the tool is a predicted contact under the 5 cm margin when it is new, and
counts at its own distance (no contact, no threat) when the trajectory's plan knew it."""

import numpy as np
import pytest

from takeapart.execution.monitor import CONTACT, CollisionMonitor
from takeapart.perception.distance_field import DistanceField
from takeapart.perception.workspace import workspace_bounds
from takeapart.planning.scene import PlanningScene
from takeapart.planning.sphere_scene import SphereScene
from takeapart.world.cell import Cell

RES = 0.03


@pytest.fixture(scope="module")
def cell():
    return Cell.load()


def _voxel_beside_the_tool(cell, robot, q, gap):
    """The centre of a map voxel (on the 0.03 m lattice) whose box is about `gap` from the
    arm at q, beside the tool, and that distance as the fast scene measures it."""
    r = cell.robot(robot)
    fast = SphereScene(cell, robot)
    p = r.kinematics.fk(q)[:3, 3]
    for dx in np.arange(0.05, 0.4, 0.005):
        c = (np.floor((p + [dx, 0.0, 0.0]) / RES) + 0.5) * RES
        f = DistanceField(workspace_bounds(cell, RES), voxel_size=RES)
        f.update(c[None])
        fast.set_field(f)
        d = float(fast.distances_batch(q[None]).d_map[0])
        if d >= gap:
            return c, d
    raise AssertionError("no voxel at that distance")


def _monitor(cell, robot, voxels):
    fast, exact = SphereScene(cell, robot), PlanningScene(cell, robot)
    for other in cell.robots:
        if other.name != robot:
            fast.set_joint_state(other.name, other.observation)
            exact.set_joint_state(other.name, other.observation)
    mon = CollisionMonitor(robot, fast, exact)
    f = DistanceField(workspace_bounds(cell, RES), voxel_size=RES)
    f.update(np.asarray(voxels))
    mon.update_map(f, np.asarray(voxels), RES)
    return mon, f


def test_a_new_voxel_gets_the_margin_a_known_one_its_distance(cell):
    robot = cell.robots[0].name
    q = cell.robot(robot).observation
    c, d = _voxel_beside_the_tool(cell, robot, q, 0.04)
    assert 0.04 <= d < 0.05  # inside the 5 cm margin plus the 1 cm contact margin
    mon, _ = _monitor(cell, robot, [c])
    new = mon.check(q)  # nothing remembered: every voxel is new
    assert new.kind == CONTACT and new.map_new
    assert new.d_min == pytest.approx(d - mon.map_margin, abs=1e-9)
    mon.remember_map()  # the plan of the trajectory knew this voxel
    known = mon.check(q)
    assert known.kind != CONTACT and not known.map_new
    assert known.d_min >= d - 1e-9  # at its own distance (the exact scene's, no nearer)

    # a second voxel, as near, that appears after the plan: the margin again
    c2 = c + [0.0, RES, 0.0]
    both = np.array([c, c2])
    f = DistanceField(workspace_bounds(cell, RES), voxel_size=RES)
    f.update(both)
    mon.update_map(f, both, RES)
    again = mon.check(q)
    assert again.kind == CONTACT and again.map_new
    # and a new plan knows both
    mon.remember_map()
    assert mon.check(q).kind != CONTACT


def test_without_occupied_centres_every_voxel_counts_with_the_margin(cell):
    robot = cell.robots[0].name
    q = cell.robot(robot).observation
    c, _ = _voxel_beside_the_tool(cell, robot, q, 0.04)
    mon, f = _monitor(cell, robot, [c])
    mon.update_map(f, None, RES)  # a field alone: which voxels the plan knew is unknown
    mon.remember_map()
    assert mon.check(q).kind == CONTACT
