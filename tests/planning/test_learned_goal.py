"""The learned goal branch: the goal state lies on the branch the demonstrations ended on,
which differs from the nearest-IK rule's where the demonstrations differ from it; without
demonstrated configurations the rule is the nearest-IK rule."""

from __future__ import annotations

import numpy as np
import pytest

from takeapart.planning import goals
from takeapart.planning.condition_limit import branch_signs
from takeapart.planning.learned_goal import branches_of, demonstrated_branches, scorer
from takeapart.planning.planner import plan_motion
from takeapart.planning.queries import build_scenes, pick_goal, start_configuration
from takeapart.planning.validity import FastValidity
from takeapart.robots.singularity import SingularityMeasure
from takeapart.world.cell import Cell


@pytest.fixture(scope="module")
def query():
    """r1's pick of cable_1 from its observation pose: scenes, start, goal pose, branches."""
    cell = Cell.load()
    r = cell.robot("r1")
    comp = cell.component("cable_1")
    scenes = build_scenes(cell, "r1", target=comp, stage="pick")
    validity = FastValidity(scenes.fast)
    q0 = start_configuration(cell, "r1", "pick", comp, validity)
    T = pick_goal(comp)
    b = goals.branches(r, validity, T, q0)
    assert b.valid.sum() >= 2  # a choice to make
    return cell, r, scenes, q0, T, b


def _demonstrated(r, T, q0, branch, n: int, rng) -> np.ndarray:
    """Final configurations of `n` demonstrations that ended near `T` on `branch`: the IK
    candidate of that branch at goals a few cm and degrees away (not the query's own goal)."""
    meas = SingularityMeasure.of(r)
    out = []
    while len(out) < n:
        Tk = T.copy()
        Tk[:3, 3] += rng.uniform(-0.04, 0.04, 3)
        a = rng.uniform(-0.1, 0.1)
        Rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        Tk[:3, :3] = Rz @ Tk[:3, :3]
        for q in goals.candidates(r, Tk, q0):
            if branch_signs(meas, q) == branch:
                out.append(q)
                break
    return np.array(out)


def test_the_learned_branch_is_the_demonstrated_one_not_the_nearest(query) -> None:
    cell, r, scenes, q0, T, b = query
    meas = SingularityMeasure.of(r)
    valid = np.flatnonzero(b.valid)
    nearest = goals.nearest_valid(b)
    assert nearest == valid[0]
    rng = np.random.default_rng(7)
    for k in valid[1:]:  # every other valid branch, demonstrated by most demonstrations
        other = branch_signs(meas, b.q[k])
        gq = np.vstack([_demonstrated(r, T, q0, other, 5, rng),
                        _demonstrated(r, T, q0, branch_signs(meas, b.q[nearest]), 2, rng)])
        counts = demonstrated_branches(meas, gq)
        assert counts[other] == 5
        score = scorer(r, gq)
        chosen = goals.learned_valid(b, score(b.q[b.valid]))
        assert chosen == k != nearest
        # the same through the planner: its goal state is that branch's candidate
        res = plan_motion(cell, scenes, "r1", q0, stage="pick", T_goal=T, planner="gmm",
                          seed=1, goal_policy="learned", goal_q=gq,
                          time_parameterise_path=False, exact_check=False)  # fmt: skip
        np.testing.assert_array_equal(res.problem.q_goal, b.q[k])
        assert res.problem.goal_policy == "learned"
        assert res.stats["goal_demonstrations"] == 7


def test_without_demonstrated_configurations_the_rule_is_the_nearest(query) -> None:
    cell, r, scenes, q0, T, b = query
    assert not scorer(r, None)(b.q).any()
    assert goals.learned_valid(b, scorer(r, None)(b.q[b.valid])) == goals.nearest_valid(b)
    # a demonstrated branch that is not valid here: the nearest valid one
    meas = SingularityMeasure.of(r)
    invalid = np.flatnonzero(~b.valid)
    if len(invalid):
        gq = _demonstrated(r, T, q0, branch_signs(meas, b.q[invalid[0]]), 3,
                           np.random.default_rng(1))
        assert goals.learned_valid(b, scorer(r, gq)(b.q[b.valid])) == goals.nearest_valid(b)
    res = {}
    for policy in ("nearest", "learned"):
        res[policy] = plan_motion(cell, scenes, "r1", q0, stage="pick", T_goal=T,
                                  planner="default", seed=1, goal_policy=policy,
                                  goal_q=np.zeros((0, 6)), time_parameterise_path=False,
                                  exact_check=False)  # fmt: skip
    np.testing.assert_array_equal(res["nearest"].problem.q_goal, res["learned"].problem.q_goal)


def test_a_tie_goes_to_the_nearer_branch(query) -> None:
    _cell, r, _scenes, q0, T, b = query
    meas = SingularityMeasure.of(r)
    valid = np.flatnonzero(b.valid)
    rng = np.random.default_rng(3)
    gq = np.vstack([_demonstrated(r, T, q0, branch_signs(meas, b.q[valid[1]]), 2, rng),
                    _demonstrated(r, T, q0, branch_signs(meas, b.q[valid[0]]), 2, rng)])
    assert goals.learned_valid(b, scorer(r, gq)(b.q[b.valid])) == valid[0]


def test_branches_are_the_three_signs(query) -> None:
    """Every IK candidate of a pose lies on a branch of its own (the eight are told apart by
    the wrist, elbow and shoulder signs), and a 2 pi shift keeps the branch."""
    _cell, r, _scenes, q0, T, b = query
    meas = SingularityMeasure.of(r)
    br = branches_of(meas, b.q)
    assert len(set(br)) == len(b)
    shifted = b.q.copy()
    shifted[:, 5] += 2 * np.pi
    assert branches_of(meas, shifted) == br


def test_the_shipped_models_carry_their_demonstrations_branches() -> None:
    """The packaged models keep the 40 final configurations of their demonstrations, each on
    the branch its demonstration's start was on (the expert kept its posture)."""
    from takeapart.learning.store import packaged_store

    cell = Cell.load()
    for robot, key in (("r1", "ur10e.three_finger_gripper"), ("r2", "ur10e.vacuum_gripper")):
        meas = SingularityMeasure.of(cell.robot(robot))
        for stage in ("pick", "place"):
            m = packaged_store().get(key, stage)
            assert m.goal_q is not None and m.goal_q.shape == (m.training.n_demos, 6)
            assert len(demonstrated_branches(meas, m.goal_q)) >= 1


def test_an_unreachable_learned_branch_falls_back_to_moveit_s_goal_states(query, monkeypatch):
    """Where RRTConnect finds no path to the learned branch within its share of the time
    (`LEARNED_SHARE`), every valid branch becomes a goal-tree root (MoveIt's goal states) for
    the rest: here the search to a single goal state is made to fail, and the query ends on
    a valid branch, the stats saying so; a learned branch that is reached needs no fallback."""
    from takeapart.planning import ompl_planner, planner
    from takeapart.planning.ompl_planner import SolveResult

    cell, r, scenes, q0, T, b = query
    kw = dict(stage="pick", T_goal=T, planner="default", seed=1, goal_policy="learned",
              time_parameterise_path=False, exact_check=False, time_limit_s=2.0)  # fmt: skip
    res = plan_motion(cell, scenes, "r1", q0, **kw)
    assert res.success and res.stats["goal_fell_back"] is False
    limits = []
    real = ompl_planner.RRTConnectQuery.solve

    def solve(self, limit):
        limits.append((len(self.goal_roots_in), limit))
        if len(self.goal_roots_in) == 1:  # the learned branch alone: no path
            return SolveResult(False, "Timeout", np.zeros((0, 6)), limit)
        return real(self, limit)

    def init(self, validity, q_start, q_goal, *a, **k):
        self.goal_roots_in = np.atleast_2d(q_goal)
        init.real(self, validity, q_start, q_goal, *a, **k)

    init.real = ompl_planner.RRTConnectQuery.__init__
    monkeypatch.setattr(ompl_planner.RRTConnectQuery, "__init__", init)
    monkeypatch.setattr(ompl_planner.RRTConnectQuery, "solve", solve)
    res = plan_motion(cell, scenes, "r1", q0, **kw)
    assert res.success and res.stats["goal_fell_back"] is True
    assert res.problem.goal_policy == "moveit"
    assert len(limits) == 2 and limits[0] == (1, pytest.approx(2.0 * planner.LEARNED_SHARE))
    assert limits[1][0] == int(b.valid.sum())
    assert any(np.allclose(res.problem.q_goal, q) for q in b.q[b.valid])
