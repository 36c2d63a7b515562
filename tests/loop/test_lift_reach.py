"""The lift off the source at the edge of the arm's reach (`LoopMotions._lift`): where 0.15 m
up leaves the reach, the straight line to it is `OutOfReach` before anything moves, and the
lift goes to the pre-grasp height instead (a random cell's module lost this way)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from takeapart.loop import LIFT_M
from takeapart.loop_motion import APPROACH_M, LoopMotions, OutOfReach
from takeapart.planning.reachable import top_down_pose
from takeapart.world.cell import Cell


def _edge_grasp(robot):
    """A top-down grasp pose 2 cm over the table, as far from the base as the arm reaches
    it with its pre-grasp (APPROACH_M up), but not LIFT_M up; and its IK solution."""
    base = robot.T_world_base[:3, 3]
    out = -np.sign(base[0]) if base[0] else 1.0
    for r in np.arange(1.0, 1.5, 0.005):
        p = base + [out * r, 0.0, 0.0]
        p[2] = 0.02
        T = top_down_pose(p, 0.0, 0.0)
        q = robot.ik.solve_nearest(T, robot.observation)
        T_pre, T_lift = T.copy(), T.copy()
        T_pre[2, 3] += APPROACH_M
        T_lift[2, 3] += LIFT_M
        if q is not None and robot.ik.solve_nearest(T_pre, q) is not None:
            if robot.ik.solve_nearest(T_lift, q) is None:
                return T, q
    raise AssertionError("no grasp at the edge of the reach")


@pytest.fixture(scope="module")
def cell():
    return Cell.load()


def test_a_lift_out_of_reach_goes_to_the_pre_grasp_height(cell):
    robot = cell.robots[0]
    T_grasp, q = _edge_grasp(robot)
    lp = LoopMotions()
    lp.cell = cell
    lp.ex = SimpleNamespace(robots={robot.name: SimpleNamespace(controller=SimpleNamespace(q=q))})
    events, lifted_to = [], []
    lp._event = lambda *a: events.append(a)

    def straight(name, T_to, rec, region=None, speed=0.05):
        lp._straight_traj(name, T_to, speed)  # raises before anything would move
        lifted_to.append(T_to[2, 3] - T_grasp[2, 3])

    lp._straight = straight
    T_lift = T_grasp.copy()
    T_lift[2, 3] += LIFT_M
    with pytest.raises(OutOfReach):
        straight(robot.name, T_lift, None)
    lp._lift(robot.name, T_grasp, (LIFT_M, APPROACH_M), None, None)
    assert lifted_to == [pytest.approx(APPROACH_M)]
    assert events and events[0][1] == "lift_lower"
    with pytest.raises(OutOfReach):  # nothing lower to fall back to
        lp._lift(robot.name, T_grasp, (LIFT_M,), None, None)
