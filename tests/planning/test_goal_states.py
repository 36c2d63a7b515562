"""MoveIt-like goal handling: several goal states become roots of RRTConnect's goal tree while
it runs, the first connection wins (OMPL's GoalStates), on a hand-made joint-space problem
with a known answer, and through `plan_motion` on the cell's own queries."""

import numpy as np
import pytest

from takeapart.planning.goals import Branches, moveit_goal_states
from takeapart.planning.ompl_planner import RRTConnectQuery
from takeapart.planning.samplers import UniformSampler

LO, HI = np.full(6, -np.pi), np.full(6, np.pi)
Q_START = np.zeros(6)
GOAL_A = np.array([2.4, 0.0, 0.0, 0.0, 0.0, 0.0])  # behind the wall at q0 in [1.0, 1.4]
GOAL_B = np.array([-2.4, 0.5, 0.0, 0.0, 0.0, 0.0])


class SlabValidity:
    """Joint space with full-width slabs: q invalid when q0 lies in one of `slabs` (so a
    goal behind a slab is unreachable from the start), optionally with an opening: the part
    of the slab where q1 < `opening` is free."""

    def __init__(self, slabs, hole=None, step=0.01):
        self.lower, self.upper = LO, HI
        self.slabs = slabs
        self.hole = hole
        self.step = step

    def is_valid(self, q) -> bool:
        q = np.asarray(q)
        if np.any(q < LO) or np.any(q > HI):
            return False
        for a, b in self.slabs:
            if a <= q[0] <= b:
                if self.hole is not None and q[1] < self.hole:
                    continue
                return False
        return True

    def check_edge(self, a, b) -> bool:
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / self.step)) + 1)
        return all(self.is_valid(a + t * (b - a)) for t in np.linspace(0.0, 1.0, n))


def _query(validity, goals, seed=1):
    rng = np.random.default_rng(seed)
    return RRTConnectQuery(
        validity, Q_START, np.asarray(goals),
        lambda space: UniformSampler(space, LO, HI, rng), seed,
    )  # fmt: skip


def test_the_blocked_branch_is_skipped_and_the_other_reached():
    # A first in the goal order but walled off completely: only B can connect
    v = SlabValidity([(1.0, 1.4)])
    for seed in (1, 2, 3):
        q = _query(v, [GOAL_A, GOAL_B], seed)
        res = q.solve(5.0)
        assert res.solved
        np.testing.assert_allclose(res.path[-1], GOAL_B, atol=1e-12)
        assert q.goal_index(res.path[-1]) == 1
        assert all(v.is_valid(p) for p in res.path)
        np.testing.assert_allclose(res.path[0], Q_START, atol=1e-12)


def test_several_goal_roots_and_the_first_connection_wins():
    # both goals behind walls with an opening at q1 < -1.8 (a fifth of the slab): the trees
    # grow for a while, RRTConnect keeps adding goal states as roots (nextGoal while sampled
    # goals < half the goal tree), and the path ends at exactly one of them
    v = SlabValidity([(0.8, 1.0), (-1.0, -0.8)], hole=-1.8)
    goals = [GOAL_A, GOAL_B, GOAL_A + [0, 0.3, 0, 0, 0, 0], GOAL_B + [0, 0, 0.3, 0, 0, 0]]
    roots = []
    for seed in range(1, 7):
        q = _query(v, goals, seed)
        res = q.solve(10.0)
        assert res.solved
        i = q.goal_index(res.path[-1])
        assert i is not None  # the path ends at one of the given goal states
        roots.append(q.goal_roots())
        assert all(
            q.validity.check_edge(a, b) for a, b in zip(res.path[:-1], res.path[1:], strict=True)
        )
    assert max(roots) >= 2  # several goal roots were in the goal tree
    assert min(roots) >= 1


def test_single_goal_keeps_one_root():
    v = SlabValidity([])
    q = _query(v, [GOAL_B])
    res = q.solve(2.0)
    assert res.solved and q.goal_roots() == 1 and q.goal_index(res.path[-1]) == 0


def test_moveit_goal_states_are_the_valid_branches_in_a_seeded_random_order():
    q = np.arange(8 * 6, dtype=float).reshape(8, 6)
    valid = np.array([1, 0, 1, 1, 0, 1, 1, 1], dtype=bool)
    b = Branches(q, np.ones(8), valid)
    a = moveit_goal_states(b, np.random.default_rng(5))
    assert sorted(a.tolist()) == np.flatnonzero(valid).tolist()
    np.testing.assert_array_equal(a, moveit_goal_states(b, np.random.default_rng(5)))
    orders = {tuple(moveit_goal_states(b, np.random.default_rng(s))) for s in range(20)}
    assert len(orders) > 5  # the order is random, drawn from the rng
    assert len(moveit_goal_states(b, np.random.default_rng(0), max_goal_samples=3)) == 3
    none = Branches(q, np.ones(8), np.zeros(8, dtype=bool))
    assert len(moveit_goal_states(none, np.random.default_rng(0))) == 0


@pytest.fixture(scope="module")
def cell():
    from takeapart.world.cell import Cell

    return Cell.load()


def test_plan_motion_with_moveit_goal_states(cell):
    from takeapart.planning import goals
    from takeapart.planning.planner import plan_motion
    from takeapart.planning.queries import build_scenes, place_goal, start_configuration
    from takeapart.planning.validity import FastValidity

    comp = cell.component("busbar_1")
    scenes = build_scenes(cell, "r1", None, target=comp, stage="place")
    v = FastValidity(scenes.fast)
    q_s = start_configuration(cell, "r1", "place", comp, v)
    T = place_goal(cell, comp)
    runs = [
        plan_motion(
            cell,
            scenes,
            "r1",
            q_s,
            stage="place",
            T_goal=T,
            planner="default",
            seed=s,
            goal_policy="moveit",
            exact_check=False,
            time_limit_s=30.0,
        )  # fmt: skip
        for s in (4, 4, 5)
    ]
    b = goals.branches(cell.robot("r1"), v, T, q_s)
    for res in runs:
        assert res.success, res.reason
        assert res.stats["goal_states"] == int(b.valid.sum()) >= 2
        # the path ends at one of the valid branches, and the problem says which
        np.testing.assert_allclose(res.path[-1], res.problem.q_goal, atol=1e-9)
        assert np.min(np.abs(b.q[b.valid] - res.path[-1]).max(axis=1)) < 1e-9
        d = res.to_dict()
        assert d["goal_policy"] == "moveit" and d["goal_states"] >= 2
    np.testing.assert_array_equal(runs[0].path, runs[1].path)  # reproducible from the seed
