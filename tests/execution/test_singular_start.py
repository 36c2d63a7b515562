"""A near-singular start (the `singular-start` fault on a hand-made scene): the world moves an
idle arm to 2 degrees from its wrist singularity; the executor takes the joint states it
reports, and the next motion leaves the singular region and keeps the plans' condition limit
beyond the start's exempt ball."""

import numpy as np

from takeapart.execution.executor import ReactiveExecutor
from takeapart.execution.replanner import make_planner
from takeapart.experiments.faults_singular import near_singular
from takeapart.planning.condition_limit import EXEMPT_RAD
from takeapart.robots.singularity import SingularityMeasure
from takeapart.sim.runtime import SimRuntime
from takeapart.world.cell import Cell


def test_an_arm_moved_near_a_singularity_starts_from_there_and_leaves_it():
    cell = Cell.load()
    sim = SimRuntime(cell)
    for r in cell.robots:
        sim.sim.set_joint_positions(r.name, r.observation)
    ex = ReactiveExecutor(cell, sim, make_planner(cell, "gmm", seed=1), count_planning_time=False)
    ex.scan()
    r2 = cell.robot("r2")
    m = SingularityMeasure.of(r2)
    q_sing = near_singular(r2.observation, "wrist", 2.0)
    assert m.condition_numbers(q_sing)[0] > 1e4
    sim.displace("r2", q_sing)
    ex.step()
    np.testing.assert_allclose(ex.robots["r2"].controller.q, q_sing, atol=1e-9)
    assert any(r == "r2" and e == "moved" for _, r, e, _ in ex.log)
    goal = r2.observation.copy()
    goal[0] += 0.6  # somewhere else, well-conditioned
    rec = ex.move("r2", goal, "away from the singular start")
    ex.run(max_time=30.0)
    sim.close()
    assert rec.status == "done", (rec.reason, ex.log)
    Q = np.asarray(rec.q_path)
    np.testing.assert_allclose(Q[0], q_sing, atol=1e-2)  # it started where it was put
    cond = m.condition_numbers(Q)
    outside = np.max(np.abs(Q - q_sing), axis=1) > EXEMPT_RAD
    assert outside.any() and cond[outside].max() <= ex.give_up.max_condition
    assert sim.real_contacts == []
