"""A robot at rest in the way of another's goal makes way (`loop_motion`): which robot the
planner's reason names, and where it goes: the valid candidate farthest from the other arm
at its goal, measured against the same scene the planner uses."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from takeapart.loop import DisassemblyLoop
from takeapart.world.cell import Cell

THREE = Path(__file__).parent.parent / "fixtures" / "cells" / "three_robots.yaml"


@pytest.fixture(scope="module")
def loop():
    lp = DisassemblyLoop(Cell.load(THREE), planner="gmm", seed=0, record=False)
    yield lp
    lp.close()


def test_the_robot_named_in_a_goal_collision_is_the_one_to_make_way(loop):
    reason = ("to drop-off: no path after 10 attempts: goal_in_collision: goal configuration "
              "violates d_min = 0.01 m (fast scene d_total 0.008 m) "
              "(nearest: r1/wrist_2_link - r3/upper_arm_link at 0.008 m)")  # fmt: skip
    assert loop._blocking_robot("r1", reason) == "r3"
    assert loop._blocking_robot("r3", reason) == "r1"
    # not for a start in collision, nor for the map, the table or the robot's own links
    assert loop._blocking_robot("r1", reason.replace("goal_in_collision", "start_invalid")) is None
    octo = reason.replace("r3/upper_arm_link", "octomap")
    assert loop._blocking_robot("r1", octo) is None
    own = reason.replace("r3/upper_arm_link", "r1/upper_arm_link")
    assert loop._blocking_robot("r1", own) is None


def test_the_way_out_is_valid_and_farther_from_the_other_arm_than_where_it_stands(loop):
    r1, r3 = loop.cell.robot("r1"), loop.cell.robot("r3")
    # r1 reaching across towards r3: its TCP over the point halfway between the two bases
    mid = 0.5 * (r1.T_world_base[:3, 3] + r3.T_world_base[:3, 3])
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # top-down
    T[:3, 3] = mid + [0.0, 0.0, 0.35]
    goal = r1.ik.solve_nearest(T, r1.observation)
    assert goal is not None
    q = loop._way_out("r3", "r1", goal[None])
    assert q is not None
    scene = loop.ex.robots["r3"].fast
    now = loop.ex.robots["r1"].controller.q.copy()
    scene.set_joint_state("r1", goal)
    d = scene.distances_batch(np.vstack([r3.observation, q]))
    scene.set_joint_state("r1", now)
    assert d.d_robot[1] >= d.d_robot[0]
    assert min(d.d_static[1], d.d_self[1], d.d_map[1]) > 0.02
    # the scene's replica of r1 is back where r1 stands
    np.testing.assert_allclose(scene.replicas["r1"].q, now)
