"""Allocation that can be carried out: a robot gets a task only if it carries the tool and
reaches both the part and its class's drop-off (issue 15, part C)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.perception.detection import Detection
from takeapart.tasks.allocation import RobotCapability, allocate
from takeapart.tasks.lookup import LookupTable
from takeapart.tasks.objects import build_tasks
from takeapart.tasks.planner import plan_tasks

F3, VAC = "three_finger_gripper", "vacuum_gripper"


def pose(x: float, y: float, z: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def disc(centre, radius):
    """Reach as a disc in the table plane (independent of any kinematics)."""
    c = np.asarray(centre, float)

    def reaches(p: np.ndarray) -> bool:
        return bool(np.linalg.norm(np.asarray(p)[:2] - c[:2]) <= radius)

    return reaches


# drop-offs: leaf cells to the right (x = +1), busbars to the left (x = -1)
PLACES = {"leaf_cell": np.array([1.0, 0.0, 0.0]), "busbar": np.array([-1.0, 0.0, 0.0]),
          "cable": np.array([-1.0, 0.5, 0.0]), "service_plug": np.array([-1.0, -0.5, 0.0])}


def three_robots():
    """a: fingers, reaches everything; b: vacuum, reaches everything; c: vacuum, standing
    near the pack and nearer every part than b, but its reach stops short of the leaf-cell
    drop-off at x = +1."""
    a = RobotCapability("a", {F3}, [-1.5, 0, 0.5], disc([0, 0], 5.0), PLACES)
    b = RobotCapability("b", {VAC}, [2.5, 0, 0.5], disc([0, 0], 5.0), PLACES)
    c = RobotCapability("c", {VAC}, [0.0, -0.3, 0.5], disc([-0.2, 0], 0.9), PLACES)
    return [a, b, c]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-0.4, 0.4), st.floats(-0.3, 0.3)), min_size=1, max_size=8))
def test_a_robot_that_cannot_reach_the_dropoff_never_gets_the_task(xy) -> None:
    dets = [Detection("leaf_cell", pose(x, y, 0.03)) for x, y in xy]
    plan = plan_tasks(dets, three_robots(), LookupTable.default())
    assert plan.plan["c"] == ()  # c has the vacuum gripper and is nearer, yet gets nothing
    assert len(plan.plan["b"]) == len(xy)
    assert plan.unassigned == ()


def test_a_robot_that_reaches_everything_shares_the_work() -> None:
    """Control: with c's reach wide enough, the nearer c does take leaf cells (so the test
    above fails if reach were ignored)."""
    a, b, c = three_robots()
    c_wide = RobotCapability("c", {VAC}, c.ee_position, disc([0, 0], 5.0), PLACES)
    dets = [Detection("leaf_cell", pose(x, 0.1, 0.03)) for x in (-0.3, 0.0, 0.3)]
    plan = plan_tasks(dets, [a, b, c_wide], LookupTable.default())
    assert len(plan.plan["c"]) >= 1


def test_no_robot_reaches_a_part_is_unassigned_naming_the_robots_tried() -> None:
    a, b, c = three_robots()
    far = RobotCapability("b", {VAC}, b.ee_position, disc([2.5, 0], 1.0), PLACES)
    dets = [Detection("leaf_cell", pose(-0.3, 0.0, 0.03))]
    tasks = build_tasks(dets, LookupTable.default()).tasks
    alloc = allocate(tasks, [a, far, c])
    assert alloc.assigned == {"a": (), "b": (), "c": ()}
    (u,) = alloc.unassigned
    assert "b cannot reach the part" in u.reason
    assert "c cannot reach the drop-off" in u.reason
    assert "a " not in u.reason  # a lacks the tool: not tried


def test_without_a_predicate_every_point_is_reached() -> None:
    r = RobotCapability("r", {VAC}, [0, 0, 0])
    dets = [Detection("leaf_cell", pose(50.0, 0.0))]
    tasks = build_tasks(dets, LookupTable.default()).tasks
    assert len(allocate(tasks, [r]).assigned["r"]) == 1


# -- the predicate the loop builds from the analytic IK ----------------------------------------


def test_ik_reach_matches_the_ur10e_envelope() -> None:
    """A UR10e reaches about 1.3 m from its shoulder: a top-down TCP 0.10 m above a table
    point 0.7 m in front of the base is reached, one 1.6 m away is not, and the answer is
    cached per point."""
    from takeapart.planning.reachable import reach_predicate, reaches_point
    from takeapart.world.cell import Cell

    cell = Cell.load()

    r = cell.robots[0]
    base = r.T_world_base
    ahead = base[:3, :3] @ np.array([1.0, 0.0, 0.0])
    near = base[:3, 3] + 0.7 * ahead
    far = base[:3, 3] + 1.6 * ahead
    assert reaches_point(r, near) and not reaches_point(r, far)
    pred = reach_predicate(r)
    assert pred(near) and not pred(far)
    calls = []
    r_ik = r.ik.solve_all
    try:
        r.ik.solve_all = lambda T: calls.append(1) or r_ik(T)  # type: ignore[method-assign]
        assert pred(near) and not pred(far)
    finally:
        r.ik.solve_all = r_ik  # type: ignore[method-assign]
    assert calls == []


def test_three_ur10e_a_third_vacuum_robot_out_of_the_dropoffs_reach_gets_no_leaf_cell(
    tmp_path,
) -> None:
    """The built-in cell with a third UR10e with a vacuum gripper behind the pack: it reaches
    the leaf cells but not the leaf-cell drop-off 1.5 m away, so r2 keeps them all; with the
    reach predicates dropped, the third robot does take some (the control)."""
    from importlib import resources
    from pathlib import Path

    import yaml

    from takeapart.commands.tasks import cell_detections, robot_capabilities
    from takeapart.planning.reachable import reaches_point
    from takeapart.world.cell import Cell

    d = yaml.safe_load((Path(str(resources.files("takeapart"))) / "config"
                        / "default_cell.yaml").read_text())  # fmt: skip
    d["robots"].append({
        "name": "third", "model": "ur10e", "tool": "vacuum_gripper",
        "base": {"xyz": [0.0, 0.95, 0.0], "rpy": [0.0, 0.0, -1.5707963]},
        "home": [3.14159, -1.5708, 1.5708, -1.5708, -1.5708, 0.0],
    })
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(d, sort_keys=False))
    cell = Cell.load(tmp_path / "c.yaml")
    third = cell.robot("third")
    leaf_drop = cell.dropoffs["leaf_cell"].center
    leaves = [c for c in cell.components if c.label == "leaf_cell"]
    assert not reaches_point(third, leaf_drop)
    assert all(reaches_point(third, c.T_world_part[:3, 3]) for c in leaves)
    dets = cell_detections(cell, np.random.default_rng(0), 0.0)
    caps = robot_capabilities(cell)
    plan = plan_tasks(dets, caps, LookupTable.default())
    assert all(t.label != "leaf_cell" for t in plan.plan["third"])
    assert sum(t.label == "leaf_cell" for t in plan.plan[caps[1].name]) == len(leaves)
    blind = [RobotCapability(c.name, c.tools, c.ee_position) for c in caps]
    plan = plan_tasks(dets, blind, LookupTable.default())
    assert any(t.label == "leaf_cell" for t in plan.plan["third"])


def test_a_robot_that_sets_no_part_of_the_class_down_never_gets_the_task() -> None:
    """`sets_down`: the loop's answer whether the robot reaches a free slot of the class's
    area (the area's centre may be in reach while its free slots are not)."""
    a, b, c = three_robots()
    c_wide = RobotCapability("c", {VAC}, c.ee_position, disc([0, 0], 5.0), PLACES,
                             sets_down=lambda label: label != "leaf_cell")  # fmt: skip
    dets = [Detection("leaf_cell", pose(x, 0.1, 0.03)) for x in (-0.3, 0.0, 0.3)]
    tasks = build_tasks(dets, LookupTable.default()).tasks
    assert c_wide.unreached(tasks[0]) == ["drop-off"]
    plan = plan_tasks(dets, [a, b, c_wide], LookupTable.default())
    assert plan.plan["c"] == () and len(plan.plan["b"]) == 3
