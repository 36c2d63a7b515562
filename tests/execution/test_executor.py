"""Reactive execution of both robots on one clock, with the real planner and monitors."""

import numpy as np
import pytest

from takeapart.execution.controller import Mode
from takeapart.execution.executor import GiveUp, ReactiveExecutor
from takeapart.execution.replanner import make_planner
from takeapart.planning.queries import pick_goal
from takeapart.sim.runtime import SimRuntime
from takeapart.world.cell import Box, Cell
from takeapart.world.transforms import pose


@pytest.fixture(scope="module")
def cell():
    return Cell.load()


def _executor(cell, planner="default", **kw):
    sim = SimRuntime(cell)
    for r in cell.robots:
        sim.sim.set_joint_positions(r.name, r.observation)
    # planning time is not charged to the clock here, so that runs are reproducible
    ex = ReactiveExecutor(
        cell, sim, make_planner(cell, planner, seed=1), count_planning_time=False, **kw
    )
    ex.set_known_objects([c.as_box() for c in cell.components])
    ex.scan()
    return ex, sim


def _pregrasp(cell, robot, cid):
    r = cell.robot(robot)
    return r.ik.solve_nearest(pick_goal(cell.component(cid)), r.observation)


def test_two_robots_on_crossing_paths_never_touch(cell):
    # the reactive layer alone: both arms start at once on crossing paths
    ex, sim = _executor(cell)
    ex.coordinate_starts = False
    # r1 reaches across to the service plug on r2's side, r2 to the module on r1's side
    recs = {
        "r1": ex.move("r1", _pregrasp(cell, "r1", "service_plug_1"), "service_plug_1"),
        "r2": ex.move("r2", _pregrasp(cell, "r2", "leaf_cell_1"), "leaf_cell_1"),
    }
    ex.run(max_time=40.0)
    sim.close()
    assert sim.real_contacts == []
    assert sim.min_separation > 0.0
    assert sum(r.near_collisions for r in recs.values()) >= 1  # the paths do cross
    for name, rec in recs.items():
        assert rec.status == "done", (name, rec.reason, ex.log)
        np.testing.assert_allclose(rec.q_path[-1], rec.q_goal, atol=1e-3)


def test_predicted_contact_stops_within_one_cycle(cell):
    ex, sim = _executor(cell)
    q_goal = _pregrasp(cell, "r2", "leaf_cell_1")
    rec = ex.move("r2", q_goal, "leaf_cell_1")
    # after planning, a box appears on the way in the robot's twin (not in the world)
    while ex.robots["r2"].state != "executing":
        ex.step()
    for _ in range(40):
        ex.step()
    rt = ex.robots["r2"]
    tcp = cell.robot("r2").kinematics.fk(rt.controller.q)[:3, 3]
    goal = pick_goal(cell.component("leaf_cell_1"))[:3, 3]
    ahead = tcp + 0.06 * (goal - tcp)  # just ahead on the way to the goal
    box = Box("ghost", pose(ahead), np.array([0.08, 0.08, 0.08]))
    rt.fast.add_box(box)
    rt.exact.add_box(box)
    stopped_at = None
    for _ in range(400):
        ex.step()
        if rec.contacts_predicted and stopped_at is None:
            stopped_at = ex.t
            assert rt.controller.mode == Mode.STOPPING  # the stop began in the same cycle
            break
    sim.close()
    assert stopped_at is not None, ex.log
    assert any(e.kind == "contact" and e.robot == "r2" for e in ex.events)


def test_give_up_rule_ends_an_impossible_motion(cell):
    ex, sim = _executor(cell, give_up=GiveUp(max_plan_failures=3, retry_wait_s=0.2))
    # a goal inside the tray floor: never plannable
    r2 = cell.robot("r2")
    q_bad = r2.ik.solve_nearest(pose((0.1, 0.1, 0.0), (np.pi, 0.0, 0.0)), r2.observation)
    rec = ex.move("r2", q_bad, "impossible")
    ex.run(max_time=20.0)
    sim.close()
    assert rec.status == "failed"
    assert "no path after 3 attempts" in rec.reason
    assert ex.t < 5.0


@pytest.mark.parametrize("route_horizon_s", [0.0, 1.0])
def test_moving_obstacle_across_the_path_triggers_avoidance_and_replan(cell, route_horizon_s):
    """The paper's reaction (avoidance, then a replan) with the look along the route off;
    with it on, the crate is seen on the route ahead first, the arm stops and replans."""
    from takeapart.world.obstacles import ScriptedObstacle

    ex, sim = _executor(cell, planner="gmm")
    ex.route_horizon_s = route_horizon_s
    r2 = cell.robot("r2")
    goal = pick_goal(cell.component("leaf_cell_1"))
    start_tcp = r2.kinematics.fk(r2.observation)[:3, 3]
    mid = 0.5 * (start_tcp + goal[:3, 3])
    # a crate, unknown to the robots (seen only by the fixed camera), crosses the straight
    # path at 0.3 m/s: it is at the path's midpoint 1 s after the robot sets off
    crate = Box("crate", pose((0.0, 0.0, 3.0)), np.array([0.12, 0.12, 0.12]), (0.9, 0.2, 0.1, 1))
    path = np.array([mid - [0, 0.3, 0], mid, mid + [0, 0.8, 0]])
    sim.add_obstacle(ScriptedObstacle(crate, np.array([0.0, 1.0, 4.0]), path))
    ex.scan()
    rec = ex.move("r2", r2.ik.solve_nearest(goal, r2.observation), "leaf_cell_1")
    ex.run(max_time=30.0)
    sim.close()
    assert rec.replans >= 1, ex.log
    if route_horizon_s == 0.0:
        assert rec.near_collisions >= 1, ex.log
        assert any(e.kind == "near" and any(p[1] == "octomap" for p in e.pairs)
                   for e in ex.events)  # fmt: skip
    else:
        assert any(ev == "stop" and "route" in d for _, r, ev, d in ex.log), ex.log
    assert rec.status == "done", (rec.reason, ex.log)
    np.testing.assert_allclose(rec.q_path[-1], rec.q_goal, atol=1e-3)
    assert sim.real_contacts == []


def _straight_planner(req, fast, exact):
    """A planner that knows no obstacle: the straight joint path, always (so that a box on
    the way stops every attempt, as an obstacle parked on the route does)."""
    from takeapart.execution.trajectory import JointTrajectory

    q = np.linspace(req.q_start, req.q_goal, 20)
    return JointTrajectory.from_positions(np.linspace(0.0, 2.0, 20), q), ""


def _blocked_run(cell, blocked_for_s, clear_at_s):
    sim = SimRuntime(cell)
    for r in cell.robots:
        sim.sim.set_joint_positions(r.name, r.observation)
    give_up = GiveUp(max_replans=3, retry_wait_s=1.0, blocked_for_s=blocked_for_s)
    ex = ReactiveExecutor(cell, sim, _straight_planner, count_planning_time=False, give_up=give_up)
    r2 = cell.robot("r2")
    q_goal = r2.observation + np.array([0.8, 0.0, 0.0, 0.0, 0.0, 0.0])  # a turn in free space
    mid = r2.kinematics.fk(0.5 * (r2.observation + q_goal))[:3, 3]
    ex.set_known_objects([Box("parked", pose(mid), np.array([0.25, 0.25, 0.25]))])
    rec = ex.move("r2", q_goal, "through")
    ex.run(until=lambda: ex.t >= clear_at_s or not ex.busy("r2"), max_time=60.0)
    ex.set_known_objects([])  # the obstacle leaves
    ex.run(max_time=30.0)
    sim.close()
    return ex, rec


def test_a_blocked_route_is_waited_for_at_a_bounded_rate_then_taken(cell):
    ex, rec = _blocked_run(cell, blocked_for_s=20.0, clear_at_s=8.0)
    assert rec.status == "done", (rec.reason, ex.log)
    assert rec.replans > 3  # more than the quick replans: it waited instead of giving up
    waits = [t for t, r, ev, _ in ex.log if r == "r2" and ev == "wait"]
    assert waits and min(np.diff(waits), default=1.0) >= 1.0 - 1e-9  # at most one a second


def test_a_route_blocked_longer_than_the_users_time_is_given_up_with_the_reason(cell):
    ex, rec = _blocked_run(cell, blocked_for_s=4.0, clear_at_s=30.0)
    assert rec.status == "failed" and "blocked" in rec.reason, rec.reason
    assert 4.0 <= rec.t_end <= 8.0


def _parked_on_the_route(cell, route_horizon_s, target="leaf_cell_1", lead_s=0.8):
    """r2 sets off across the pack; once its tool moves at 0.8 m/s, a 15 cm box comes down
    onto its route where the tool will be `lead_s` later (from 0.2 m above, in 0.3 s), stays
    3 s and is taken away (gone within a cycle: lifted, it would pass through the arm that
    stopped beside it)."""
    from takeapart.world.obstacles import ScriptedObstacle

    ex, sim = _executor(cell, planner="default")
    ex.route_horizon_s = route_horizon_s
    r2 = cell.robot("r2")
    rec = ex.move("r2", _pregrasp(cell, "r2", target), target)
    ctl = ex.robots["r2"].controller

    def fast() -> bool:
        J = r2.kinematics.jacobian(ctl.q)
        return ctl.mode == Mode.TRACKING and np.linalg.norm((J @ ctl.qd)[:3]) > 0.8

    ex.run(until=fast, max_time=10.0)
    assert fast()
    path = ctl.ahead(0.02)
    assert len(path) > lead_s / 0.02
    park = r2.kinematics.fk(path[int(round(lead_s / 0.02))])[:3, 3]
    t = ex.t
    box = Box("parked", pose(park + [0, 0, 0.2]), np.array([0.15, 0.15, 0.15]), (0.9, 0.3, 0.1, 1))
    times = np.array([t, t + 0.3, t + 3.3, t + 3.3 + ex.dt / 2])
    sim.add_obstacle(ScriptedObstacle(box, times, np.array([park + [0, 0, 0.2], park, park,
                                                            park + [0, 0, 3.0]])))  # fmt: skip
    ex.run(max_time=30.0)
    sim.close()
    return ex, sim, rec


def test_a_box_parked_on_the_route_ahead_is_stopped_for_in_time():
    """The look along the route sees the box on the trajectory ahead as soon as the map holds
    it, and the arm brakes while it can (the check at the arm's own configuration alone
    stops it 1 cm before the box: too late at speed, and the arm meets it)."""
    cell = Cell.load()
    ex, sim, rec = _parked_on_the_route(cell, route_horizon_s=1.0)
    assert any(r == "r2" and ev == "stop" and "route" in d for _, r, ev, d in ex.log), ex.log
    assert sim.real_contacts == []
    assert rec.status == "done", (rec.reason, ex.log)
    np.testing.assert_allclose(rec.q_path[-1], rec.q_goal, atol=1e-3)
