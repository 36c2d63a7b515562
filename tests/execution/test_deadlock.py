"""A forced deadlock between two arms (`execution.deadlock`): each one's goal lies behind the
other's tool, so neither can plan while the other stands there; detected, resolved by the
rule (the later robot backs off along its way, the other passes), without contact."""

import numpy as np
import pytest

from takeapart.execution.executor import ReactiveExecutor
from takeapart.execution.replanner import make_planner
from takeapart.sim.runtime import SimRuntime
from takeapart.world.cell import Cell
from takeapart.world.transforms import pose

DOWN = (np.pi, 0.0, 0.0)


@pytest.fixture(scope="module")
def cell():
    return Cell.load()


def _q(cell, robot: str, p) -> np.ndarray:
    r = cell.robot(robot)
    q = r.ik.solve_nearest(pose(p, DOWN), r.observation)
    assert q is not None
    return q


def test_two_arms_that_block_each_others_goals_resolve_without_contact(cell):
    sim = SimRuntime(cell)
    for r in cell.robots:
        sim.sim.set_joint_positions(r.name, r.observation)
    ex = ReactiveExecutor(cell, sim, make_planner(cell, "default", seed=1),
                          count_planning_time=False)  # fmt: skip
    ex.scan()
    # both tools into the middle, 0.4 m apart across it
    a = {"r1": _q(cell, "r1", (-0.05, -0.2, 0.35)), "r2": _q(cell, "r2", (0.05, 0.2, 0.35))}
    first = {n: ex.move(n, q, f"{n} to the middle") for n, q in a.items()}
    ex.run(max_time=30.0)
    assert all(m.status == "done" for m in first.values()), ex.log
    # each goal behind the other's tool (seen from this arm), where the other's wrist is now;
    # the two goals themselves are compatible (7 cm apart)
    goal = {"r1": _q(cell, "r1", (0.10, 0.2, 0.35)), "r2": _q(cell, "r2", (-0.10, -0.2, 0.35))}
    for n in ("r1", "r2"):
        d = ex.robots[n].fast.distances_batch(goal[n]).d_robot[0]
        assert d < 0.0, (n, d)  # the goal is taken by the other arm: no plan can reach it
    second = {n: ex.move(n, q, f"{n} past the other") for n, q in goal.items()}
    ex.run(max_time=90.0)
    sim.close()
    events = [(r, e, d) for _, r, e, d in ex.log]
    assert ("r2", "deadlock") in [(r, e) for r, e, _ in events], ex.log
    assert ("r2", "deadlock_resolved") in [(r, e) for r, e, _ in events], ex.log
    for n, m in second.items():
        assert m.status == "done", (n, m.reason, ex.log[-20:])
        np.testing.assert_allclose(m.q_path[-1], goal[n], atol=1e-3)
    assert sim.real_contacts == []
