"""Start coordination (`execution.coordination`): an arm whose trajectory crosses another
arm's way waits to start until that way is clear, so that the two never come near."""

import numpy as np
import pytest

from takeapart.execution.controller import JointController
from takeapart.execution.coordination import first_conflict, paired_distances, trajectory_samples
from takeapart.execution.executor import ReactiveExecutor
from takeapart.execution.replanner import make_planner
from takeapart.planning.queries import pick_goal
from takeapart.sim.runtime import SimRuntime
from takeapart.world.cell import Cell


@pytest.fixture(scope="module")
def cell():
    return Cell.load()


def _pregrasp(cell, robot, cid):
    r = cell.robot(robot)
    return r.ik.solve_nearest(pick_goal(cell.component(cid)), r.observation)


def _run(cell, coordinate: bool):
    sim = SimRuntime(cell)
    for r in cell.robots:
        sim.sim.set_joint_positions(r.name, r.observation)
    ex = ReactiveExecutor(cell, sim, make_planner(cell, "default", seed=1),
                          count_planning_time=False)  # fmt: skip
    ex.coordinate_starts = coordinate
    ex.set_known_objects([c.as_box() for c in cell.components])
    ex.scan()
    gap = [np.inf]  # the arms' distance while both move

    def watch(e):
        if all(rt.controller.moving for rt in e.robots.values()):
            r1 = e.robots["r1"]
            gap.append(float(r1.fast.distances_batch(r1.controller.q).d_robot[0]))

    ex.step_hooks.append(watch)
    # r1 reaches across to the service plug on r2's side, r2 to the module on r1's side
    recs = {
        "r1": ex.move("r1", _pregrasp(cell, "r1", "service_plug_1"), "service_plug_1"),
        "r2": ex.move("r2", _pregrasp(cell, "r2", "leaf_cell_1"), "leaf_cell_1"),
    }
    ex.run(max_time=40.0)
    sim.close()
    return ex, sim, recs, min(gap)


def test_crossing_paths_wait_instead_of_meeting(cell):
    ex0, _, recs0, gap0 = _run(cell, coordinate=False)
    # without coordination the two arms meet within epsilon while both move (the reactive
    # layer's case)
    assert gap0 < 0.15 and sum(r.near_collisions for r in recs0.values()) >= 1
    ex, sim, recs, gap = _run(cell, coordinate=True)
    assert sim.real_contacts == []
    events = [(r, e) for _, r, e, _ in ex.log]
    assert ("r2", "way_wait") in events, ex.log  # the later arm waited for the first one
    assert ("r1", "way_wait") not in events
    assert sum(r.near_collisions for r in recs.values()) == 0, ex.log
    assert gap >= 0.15  # never within epsilon of each other while both move
    for name, rec in recs.items():
        assert rec.status == "done", (name, rec.reason, ex.log)
        np.testing.assert_allclose(rec.q_path[-1], rec.q_goal, atol=1e-3)
    # r2 started only when r1's rest kept clear of its trajectory: later than without waiting
    assert _first_move(recs["r2"]) > _first_move(recs0["r2"]) + 0.5


def _first_move(rec) -> float:
    q = np.asarray(rec.q_path)
    moved = np.flatnonzero(np.max(np.abs(q - q[0]), axis=1) > 1e-6)
    return rec.t_path[moved[0]]


def test_conflict_rule_by_hand(cell):
    """The rule on hand-made ways: a way through where the other arm will be is a conflict;
    the same way once the other arm stands elsewhere is not; a standing arm needs only the
    standing clearance."""
    ex = ReactiveExecutor(cell, SimRuntime(cell), make_planner(cell, "default", seed=1),
                          count_planning_time=False)  # fmt: skip
    fast = ex.robots["r1"].fast
    r1, r2 = cell.robot("r1"), cell.robot("r2")
    a = _pregrasp(cell, "r1", "service_plug_1")  # r1's tool over r2's side
    b = _pregrasp(cell, "r2", "service_plug_1")  # r2's tool at the same place
    own = trajectory_samples(np.array([0.0, 2.0]), np.stack([r1.observation, a]), 0.04)
    d_end = paired_distances(fast, a[None], "r2", b[None])[0]
    assert d_end < 0.0  # both tools at one place: they would overlap
    other = trajectory_samples(np.array([0.0, 2.0]), np.stack([r2.observation, b]), 0.04)
    c = first_conflict(fast, own, {"r2": other}, 0.04, 1.0, 0.15)
    assert c is not None and c.robot == "r2" and c.moving and 0.0 < c.t_s <= 2.0
    # the other stands at its observation pose: r1's way keeps epsilon clear of it
    d_obs = paired_distances(fast, own, "r2", np.repeat(r2.observation[None], len(own), 0))
    assert d_obs.min() > 0.15
    assert first_conflict(fast, own, {"r2": r2.observation[None]}, 0.04, 1.0, 0.15) is None
    # an arm that stands where this one's way ends: a conflict, with an arm that stands
    c = first_conflict(fast, own, {"r2": b[None]}, 0.04, 1.0, 0.15)
    assert c is not None and not c.moving and 0.0 < c.t_s <= 2.0
    # the same way backwards starts inside the other arm and leaves it: every step takes it
    # away, so waiting gains nothing and it is no conflict
    d_back = paired_distances(fast, own[::-1], "r2", np.repeat(b[None], len(own), 0))
    assert d_back[0] < 0.15 and np.all(np.diff(d_back) >= -1e-9)
    assert first_conflict(fast, own[::-1], {"r2": b[None]}, 0.04, 1.0, 0.15) is None


def test_ahead_follows_the_trajectory_and_the_stop():
    from takeapart.execution.trajectory import JointTrajectory

    lo, hi = np.full(6, -6.0), np.full(6, 6.0)
    ctl = JointController(np.zeros(6), lo, hi, np.full(6, 2.0), np.full(6, 4.0), 125.0)
    q1 = np.full(6, 0.5)
    ctl.follow(JointTrajectory.from_positions(np.array([0.0, 1.0]), np.stack([np.zeros(6), q1])))
    for _ in range(25):
        ctl.step()
    ahead = ctl.ahead(0.1)
    np.testing.assert_allclose(ahead[0], ctl.q)
    np.testing.assert_allclose(ahead[-1], q1)
    # 0.2 s done: 0.8 s left, at 0, 0.1, ..., 0.8 s from now (0.05 rad a step on this ramp)
    assert len(ahead) == 9
    np.testing.assert_allclose(np.diff(ahead[:, 0]), 0.05, atol=1e-9)
    # a controlled stop: the samples run along qd and end where the controller comes to rest
    ctl.stop()
    ahead = ctl.ahead(0.01)
    while ctl.moving:
        ctl.step()
    np.testing.assert_allclose(ahead[-1], ctl.q, atol=1e-3)
