"""The MoveIt-like goal policy through the executor and its planner (issue 17): a motion to a
pose goal offers every valid goal state to RRTConnect as goal roots, the motion ends at one of
them, replans re-offer the whole set, and under the condition-number limit only the goal
states on the start's branch are planned to."""

import numpy as np
import pytest

import takeapart.execution.replanner as replanner
from takeapart.execution.executor import GiveUp, ReactiveExecutor
from takeapart.execution.records import PlanRequest
from takeapart.planning import goals
from takeapart.planning.condition_limit import branch_signs, start_branch_goal_states
from takeapart.planning.queries import pick_goal
from takeapart.planning.validity import FastValidity
from takeapart.robots.singularity import SingularityMeasure
from takeapart.sim.runtime import SimRuntime
from takeapart.world.cell import Cell


@pytest.fixture(scope="module")
def cell():
    return Cell.load()


@pytest.fixture
def spy(monkeypatch):
    """Every `plan_motion` call of the executor's planner and its result."""
    calls = []
    real = replanner.plan_motion

    def recording(*args, **kw):
        res = real(*args, **kw)
        calls.append((kw, res))
        return res

    monkeypatch.setattr(replanner, "plan_motion", recording)
    return calls


def _executor(cell, give_up):
    sim = SimRuntime(cell)
    for r in cell.robots:
        sim.sim.set_joint_positions(r.name, r.observation)
    planner = replanner.make_planner(cell, "default", seed=3)
    ex = ReactiveExecutor(cell, sim, planner, count_planning_time=False, give_up=give_up)
    ex.set_known_objects([c.as_box() for c in cell.components])
    ex.scan()
    return ex, sim


def _goal_states(cell, ex, robot, cid):
    """The loop's rule: every valid branch of the pre-grasp, in the executor scene with the
    loop's margin, in a seeded random order."""
    r = cell.robot(robot)
    T = pick_goal(cell.component(cid))
    b = goals.branches(r, goals.SceneCheck(ex.robots[robot].fast), T, r.observation)
    return b.q[goals.moveit_goal_states(b, np.random.default_rng(11))], T


def test_a_motion_offers_every_goal_state_and_ends_at_one(cell, spy):
    robot = cell.robots[0].name
    ex, sim = _executor(cell, GiveUp(max_condition=None))
    try:
        Q, T = _goal_states(cell, ex, robot, cell.components[0].id)
        assert len(Q) >= 3  # a pre-grasp over the pack: several valid arm branches
        m = ex.move(robot, Q[0], "to pre-grasp", goal_states=Q)
        ex.run(until=lambda: not ex.busy(robot), max_time=60.0)
        assert m.status == "done", m.reason
        kw, res = spy[0]
        np.testing.assert_array_equal(kw["q_goal"], Q)  # the whole set reached the planner
        assert res.success and res.stats["goal_states"] == len(Q)
        assert res.stats["goal_roots"] >= 1
        # the motion ends at one of the goal states, the one the planner says it reached,
        # and the executor holds it as the motion's goal
        end = np.asarray(m.q_path[-1])
        d = np.max(np.abs(Q - end), axis=1)
        assert d.min() < 1e-3
        np.testing.assert_allclose(m.q_goal, Q[res.stats["reached_goal"]], atol=1e-9)
        # and at the pose asked for
        T_end = cell.robot(robot).kinematics.fk(end)
        assert np.linalg.norm(T_end[:3, 3] - T[:3, 3]) < 2e-3
    finally:
        sim.close()


def test_a_replan_re_offers_the_whole_set_in_a_new_order(cell, spy):
    robot = cell.robots[0].name
    ex, sim = _executor(cell, GiveUp(max_condition=None))
    try:
        Q, _ = _goal_states(cell, ex, robot, cell.components[0].id)
        rt = ex.robots[robot]
        plan = replanner.make_planner(cell, "default", seed=5)
        orders = []
        for k in range(6):
            req = PlanRequest(robot, rt.controller.q.copy(), Q[0], replan=k > 0,
                              goal_states=Q)  # fmt: skip
            traj, why = plan(req, rt.fast, rt.exact)
            assert traj is not None, why
            given = np.asarray(spy[-1][0]["q_goal"])
            # the same states, none left out, none added
            assert sorted(map(tuple, given)) == sorted(map(tuple, Q))
            orders.append(tuple(int(np.argmin(np.abs(Q - g).max(axis=1))) for g in given))
            # the trajectory ends at one of them
            assert np.min(np.abs(Q - traj.q[-1]).max(axis=1)) < 1e-6
        assert orders[0] == tuple(range(len(Q)))  # the first plan: the loop's order
        assert len(set(orders[1:])) > 1  # replans: new orders, as MoveIt's fresh samples
    finally:
        sim.close()


def test_under_the_condition_limit_only_the_start_branch_is_planned_to(cell, spy):
    robot = cell.robots[0].name
    r = cell.robot(robot)
    ex, sim = _executor(cell, GiveUp(max_condition=1e4))
    try:
        Q, _ = _goal_states(cell, ex, robot, cell.components[0].id)
        meas = SingularityMeasure.of(r)
        start = branch_signs(meas, r.observation)
        on = [branch_signs(meas, q) == start for q in Q]
        assert any(on) and not all(on)  # some goal states lie on other branches
        kept, dropped = start_branch_goal_states(
            r, FastValidity(ex.robots[robot].fast), r.observation, Q
        )
        assert dropped == len(Q) - sum(on) and len(kept) == sum(on)
        m = ex.move(robot, Q[0], "to pre-grasp", goal_states=Q)
        ex.run(until=lambda: not ex.busy(robot), max_time=60.0)
        assert m.status == "done", m.reason
        res = spy[0][1]
        assert res.stats["condition_limit"]["goal_states_other_branch"] == dropped
        assert res.stats["goal_states"] == len(kept)
        # the motion ends on the start's branch, at a goal state offered
        end = np.asarray(m.q_path[-1])
        assert branch_signs(meas, end) == start
        assert np.min(np.abs(Q - end).max(axis=1)) < 1e-3
    finally:
        sim.close()
