"""The simulated gripper: the tool says only open, close and holding; which part it closes on
and where that part then sits is the world's (the loop never asks)."""

from __future__ import annotations

import numpy as np
import pytest

from takeapart.grasping import GRASP_CLEARANCE_M
from takeapart.runtime.interfaces import JointCommand
from takeapart.sim.runtime import READY_RANGE_M, SimRuntime, TruthSealed
from takeapart.world.cell import Cell
from takeapart.world.transforms import pose


@pytest.fixture(scope="module")
def cell():
    return Cell.load()


@pytest.fixture
def rt(cell):
    """A fresh simulated runtime of the built-in cell (closed after the test)."""
    runtime = SimRuntime(cell)
    yield runtime
    runtime.close()


def _leaf(cell) -> str:
    return next(c.id for c in cell.components if c.label == "leaf_cell")


def _tcp_over(rt, robot, p, height):
    """Put the arm's TCP `height` above the world point p, tool pointing down."""
    r = rt.cell.robot(robot)
    q = r.ik.solve_nearest(pose(np.asarray(p) + [0, 0, height], (np.pi, 0.0, 0.0)), r.home)
    assert q is not None
    rt.robots[robot].write(JointCommand(q))
    rt.step()
    return q


def _top(sim, cid):
    c = next(c for c in sim.cell.components if c.id == cid)
    return sim.body_pose(cid)[:3, 3] + [0, 0, c.size[2] / 2]


def test_close_over_a_part_holds_it_lifted_and_rigid_until_open(cell, rt):
    sim = rt.sim
    robot = cell.robots[-1].name
    part = _leaf(cell)
    T0 = sim.body_pose(part)
    q = _tcp_over(rt, robot, _top(sim, part), 0.0)
    g = rt.grippers[robot]
    assert not g.holding()
    assert g.close()
    assert g.holding() and sim.attached() == {part: robot}
    # closing drew it GRASP_CLEARANCE_M up onto the tool
    np.testing.assert_allclose(sim.body_pose(part)[2, 3], T0[2, 3] + GRASP_CLEARANCE_M)
    T_tcp_part = np.linalg.inv(sim.link_pose(robot, "tcp")) @ sim.body_pose(part)
    q2 = q + np.array([0.3, -0.2, 0.1, 0.0, 0.0, 0.3])
    rt.robots[robot].write(JointCommand(q2))
    rt.step()
    np.testing.assert_allclose(
        sim.body_pose(part), sim.link_pose(robot, "tcp") @ T_tcp_part, atol=1e-9
    )
    g.open()
    assert not g.holding() and part not in sim.attached()
    T_left = sim.body_pose(part)
    rt.robots[robot].write(JointCommand(q))
    rt.step()
    np.testing.assert_array_equal(sim.body_pose(part), T_left)  # it stays where let go


def test_close_over_nothing_holds_nothing(cell, rt):
    robot = cell.robots[-1].name
    # over the middle of the table, far from every part
    _tcp_over(rt, robot, cell.robot(robot).T_world_base[:3, 3] * 0.5 + [0, 0.9, 0.3], 0.0)
    assert not rt.grippers[robot].close()
    assert not rt.grippers[robot].holding()
    # a part 6 cm under the TCP is out of the tool's reach too
    part = _leaf(cell)
    _tcp_over(rt, robot, _top(rt.sim, part), 0.06)
    assert not rt.grippers[robot].close()


def test_drop_lets_the_part_fall_onto_what_lies_under_it(cell, rt):
    sim = rt.sim
    robot = cell.robots[-1].name
    part = next(c for c in cell.components if c.label == "leaf_cell")
    support_z = sim.body_pose(part.id)[2, 3] - part.size[2] / 2  # the tray floor
    _tcp_over(rt, robot, _top(sim, part.id), 0.0)
    assert rt.grippers[robot].close()
    _tcp_over(rt, robot, _top(sim, part.id), 0.20)  # carried 20 cm up
    assert sim.body_pose(part.id)[2, 3] > support_z + 0.2
    assert rt.grippers[robot].drop() == part.id
    assert not rt.grippers[robot].holding()
    np.testing.assert_allclose(
        sim.body_pose(part.id)[2, 3] - part.size[2] / 2, support_z, atol=1e-3
    )


def test_contact_with_the_part_under_the_open_tool_is_by_design_until_it_leaves(cell, rt):
    sim = rt.sim
    robot = cell.robots[-1].name
    tool = f"{robot}/tool_link"
    part = _leaf(cell)
    _tcp_over(rt, robot, _top(sim, part), 0.10)  # the pre-grasp
    rt.grippers[robot].open()
    assert frozenset((tool, part)) in sim._allowed
    _tcp_over(rt, robot, _top(sim, part), 0.10 + READY_RANGE_M + 0.05)  # gone up
    rt.step()
    assert frozenset((tool, part)) not in sim._allowed


def test_a_sealed_runtime_gives_no_truth(cell):
    rt = SimRuntime(cell)
    try:
        rt.seal()
        with pytest.raises(TruthSealed):
            rt.sim.body_pose(cell.components[0].id)
        # the interfaces still work: joint states, the clock, the cameras
        r = cell.robots[0].name
        assert rt.robots[r].read().q.shape == (6,)
        rt.step()
        assert next(iter(rt.cameras.values())).capture() is not None
    finally:
        rt.close()


def test_slip_shifts_and_turns_the_part_in_the_tool(cell, rt):
    sim = rt.sim
    robot = cell.robots[-1].name
    part = _leaf(cell)
    _tcp_over(rt, robot, _top(sim, part), 0.0)
    assert rt.grippers[robot].close()
    T_tcp = sim.link_pose(robot, "tcp")
    before = np.linalg.inv(T_tcp) @ sim.body_pose(part)
    assert rt.grippers[robot].slip(np.array([0.02, -0.01]), np.radians(5.0)) == part
    after = np.linalg.inv(T_tcp) @ sim.body_pose(part)
    np.testing.assert_allclose(after[:2, 3] - before[:2, 3], [0.02, -0.01], atol=1e-9)
    dyaw = np.arctan2(after[1, 0], after[0, 0]) - np.arctan2(before[1, 0], before[0, 0])
    np.testing.assert_allclose(dyaw, np.radians(5.0), atol=1e-9)
    assert rt.grippers[robot].holding()
