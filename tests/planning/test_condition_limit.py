"""The condition-number limit in the validity of plans (`planning.condition_limit`): states,
edges, exempt ends, branches, and a detour around a box that the unconstrained planner takes
through a singularity while the limited one keeps under the limit."""

import numpy as np
import pytest

from takeapart.planning.condition_limit import ConditionLimit, branch_signs
from takeapart.planning.planner import plan_motion
from takeapart.planning.queries import build_scenes
from takeapart.planning.reach import densify
from takeapart.planning.validity import FastValidity
from takeapart.robots.singularity import SingularityMeasure
from takeapart.world.cell import Box, Cell
from takeapart.world.transforms import pose


@pytest.fixture(scope="module")
def cell():
    return Cell.load()


def _wrist(cell, q5: float) -> np.ndarray:
    q = cell.robot("r2").observation.copy()
    q[4] = q5
    return q


def test_the_batched_measure_is_the_reported_one(cell):
    r = cell.robot("r2")
    m = SingularityMeasure.of(r)
    Q = np.random.default_rng(0).uniform(-3, 3, (50, 6))
    ref = np.array([r.kinematics.manipulability(q).condition_number for q in Q])
    np.testing.assert_allclose(m.condition_numbers(Q), ref, rtol=1e-8)
    # the same Jacobian up to the base's rotation: the same singular values
    for q in Q[:5]:
        np.testing.assert_allclose(np.linalg.svd(m.jacobians(q)[0], compute_uv=False),
                                   np.linalg.svd(r.kinematics.jacobian(q), compute_uv=False),
                                   rtol=1e-9, atol=1e-12)  # fmt: skip


def test_states_edges_and_exempt_ends(cell):
    r = cell.robot("r2")
    m = SingularityMeasure.of(r)
    well, near = _wrist(cell, -0.5), _wrist(cell, -0.03)  # cond about 350 and 7e4
    assert m.condition_numbers(near)[0] > 1e4 > m.condition_numbers(well)[0]
    lim = ConditionLimit.for_query(r, 1e4, well, well[None])
    assert lim.ok_states(np.stack([well, near])).tolist() == [True, False]
    # an edge from well-conditioned ends through the wrist singularity is refused; one that
    # stays on its side is not
    other = _wrist(cell, -0.8)
    assert lim.ok_edges(np.stack([well, well]), np.stack([other, _wrist(cell, 0.5)])).tolist() \
        == [True, False]  # fmt: skip
    # a start above the limit: exempt near it (the path may leave), not elsewhere
    lim = ConditionLimit.for_query(r, 1e4, near, well[None])
    assert lim.applies and len(lim.ends) == 1
    far_near = near.copy()
    far_near[0] += 1.0  # as singular (q1 does not change cond), but far from the start
    assert lim.ok_states(np.stack([near, far_near])).tolist() == [True, False]


def test_not_applied_across_branches(cell):
    r = cell.robot("r2")
    m = SingularityMeasure.of(r)
    a, b = _wrist(cell, -0.5), _wrist(cell, 0.5)
    assert branch_signs(m, a) != branch_signs(m, b)
    lim = ConditionLimit.for_query(r, 1e4, a, b[None])
    assert not lim.applies and "branches" in lim.note
    assert lim.ok_edges(a, b).all()


def test_a_detour_keeps_the_limit_where_the_unconstrained_one_crosses(cell):
    r = cell.robot("r2")
    m = SingularityMeasure.of(r)
    sc = build_scenes(cell, "r2", None)
    box = Box("wall", pose((0.255, 0.638, 0.36)), np.array([0.3, 0.3, 0.3]))
    sc.fast.add_box(box)
    sc.exact.add_box(box)
    qa = np.array([2.958, -1.032, 1.183, -1.546, -1.87, -1.298])
    qb = np.array([1.47, -1.123, 1.217, -1.061, -1.865, -2.488])
    v = FastValidity(sc.fast)
    assert v.is_valid(qa) and v.is_valid(qb) and not v.check_edge(qa, qb)  # a detour it is
    assert branch_signs(m, qa) == branch_signs(m, qb)
    peaks = {}
    for lim in (None, 1e4):
        res = plan_motion(cell, sc, "r2", qa, stage="pick", q_goal=qb, planner="default",
                          seed=1, max_condition=lim, exact_check=False)  # fmt: skip
        assert res.success, res.reason
        peaks[lim] = float(m.condition_numbers(densify(res.path, v.R, 0.005)).max())
        if lim is not None:
            assert res.stats["condition_limit"]["applies"]
            assert m.condition_numbers(res.trajectory.q).max() <= lim
    assert peaks[None] > 1e6  # the unconstrained detour passes by a singularity
    assert peaks[1e4] <= 1e4


def test_a_goal_on_another_branch_is_reached_on_the_starts_branch(cell):
    r = cell.robot("r2")
    m = SingularityMeasure.of(r)
    sc = build_scenes(cell, "r2", None)
    v = FastValidity(sc.fast)
    q_s = r.observation.copy()
    T = r.kinematics.fk(q_s)
    T[:3, 3] += [-0.2, 0.1, -0.3]
    flipped = [q for q in r.ik.solve_sorted(T, q_s)
               if branch_signs(m, q)[0] != branch_signs(m, q_s)[0] and v.is_valid(q)]  # fmt: skip
    assert flipped  # the same pose with the wrist flipped
    res = plan_motion(cell, sc, "r2", q_s, stage="pick", q_goal=flipped[0], planner="default",
                      seed=1, max_condition=1e4, exact_check=False)  # fmt: skip
    assert res.success, res.reason
    assert res.stats["condition_limit"]["goal_to_start_branch"]
    assert branch_signs(m, res.path[-1]) == branch_signs(m, q_s)
    np.testing.assert_allclose(r.kinematics.fk(res.path[-1]), T, atol=1e-6)  # the same pose
    assert m.condition_numbers(densify(res.path, v.R, 0.005)).max() <= 1e4


def test_a_goal_reachable_only_on_another_branch_fails_with_why(cell):
    """Where the goal pose's solution on the start's branch collides, the only goal left
    lies across a singular set: under the limit the plan fails and names what blocks the
    start's branch (the executor then waits or gives up); without the limit the path crosses
    the singularity."""
    r = cell.robot("r2")
    m = SingularityMeasure.of(r)
    sc = build_scenes(cell, "r2", None)
    v = FastValidity(sc.fast)
    q_s = r.observation.copy()
    T = r.kinematics.fk(q_s)
    T[:3, 3] += [-0.2, 0.1, -0.3]
    sols = [q for q in r.ik.solve_sorted(T, q_s) if v.is_valid(q)]
    want = branch_signs(m, q_s)
    q_same = next(q for q in sols if branch_signs(m, q) == want)
    q_flip = next(q for q in sols if branch_signs(m, q)[0] != want[0])
    # a box at the start branch's wrist: that solution collides, the flipped one does not
    wrist = r.kinematics.link_poses(q_same)[4, :3, 3] + [0.0, 0.0, 0.02]
    box = Box("wall", pose(tuple(wrist)), np.array([0.06, 0.06, 0.06]))
    sc.fast.add_box(box)
    sc.exact.add_box(box)
    v = FastValidity(sc.fast)
    assert v.is_valid(q_s) and v.is_valid(q_flip) and not v.is_valid(q_same)
    res = plan_motion(cell, sc, "r2", q_s, stage="pick", q_goal=q_flip, planner="default",
                      seed=1, max_condition=1e4, exact_check=False)  # fmt: skip
    assert not res.success
    assert res.reason.startswith("goal_in_collision: every goal state lies on another")
    assert "wall" in res.reason  # what blocks the start's branch
    free = plan_motion(cell, sc, "r2", q_s, stage="pick", q_goal=q_flip, planner="default",
                       seed=1, max_condition=None, exact_check=False)  # fmt: skip
    assert free.success, free.reason
    assert m.condition_numbers(densify(free.path, v.R, 0.005)).max() > 1e4  # it crosses
