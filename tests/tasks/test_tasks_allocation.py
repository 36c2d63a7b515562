"""Stages 2 and 3: priority sorting (Table I order) and the tool partition."""

from __future__ import annotations

import numpy as np
import pytest

from takeapart.perception.detection import Detection
from takeapart.tasks.allocation import RobotCapability, allocate
from takeapart.tasks.lookup import LookupTable
from takeapart.tasks.objects import build_tasks
from takeapart.tasks.planner import plan_tasks
from takeapart.tasks.sorting import priority_levels, priority_sort

F3, VAC = "three_finger_gripper", "vacuum_gripper"


def pose(x: float, y: float, z: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def test_table_one_order_beats_distance(rng):
    """One robot with both tools: the list follows Table I even though the cable is closest
    and the screw farthest."""
    dets = [
        Detection("cable", pose(0.1, 0)),
        Detection("busbar", pose(0.2, 0)),
        Detection("service_plug", pose(0.3, 0)),
        Detection("leaf_cell", pose(0.4, 0)),
        Detection("screw", pose(0.5, 0)),
    ]
    robot = RobotCapability("r", {F3, VAC}, [0, 0, 0])
    for _ in range(3):
        shuffled = [dets[i] for i in rng.permutation(len(dets))]
        plan = plan_tasks(shuffled, [robot], LookupTable.default())
        assert [t.label for t in plan.plan["r"]] == [
            "screw",
            "leaf_cell",
            "service_plug",
            "busbar",
            "cable",
        ]
        assert [t.priority for t in plan.plan["r"]] == [1, 2, 3, 4, 5]
        # legs: 0 -> 0.5 -> 0.4 -> 0.3 -> 0.2 -> 0.1
        assert [t.cost_m for t in plan.plan["r"]] == pytest.approx([0.5, 0.1, 0.1, 0.1, 0.1])


def test_priority_sort_and_levels():
    table = LookupTable.default()
    scene = build_tasks(
        [
            Detection(lbl, pose(i * 0.1, 0))
            for i, lbl in enumerate(["cable", "screw", "leaf_cell", "screw", "cable", "busbar"])
        ],
        table,
    )
    assert [t.id for t in priority_sort(reversed(scene.tasks))] == [
        "screw_1",
        "screw_2",
        "leaf_cell_1",
        "busbar_1",
        "cable_1",
        "cable_2",
    ]
    levels = priority_levels(scene.tasks)
    assert [(p, len(ts)) for p, ts in levels] == [(1, 2), (2, 1), (4, 1), (5, 2)]


def case_study_three():
    """The paper's case study III: three leaf cells, a cable, a busbar and a service plug."""
    return [
        Detection("leaf_cell", pose(0.60, -0.20, 0.10)),
        Detection("leaf_cell", pose(0.60, 0.00, 0.10)),
        Detection("leaf_cell", pose(0.60, 0.20, 0.10)),
        Detection("cable", pose(0.40, 0.30, 0.15)),
        Detection("busbar", pose(0.45, -0.30, 0.12)),
        Detection("service_plug", pose(0.50, 0.35, 0.15)),
    ]


def test_tool_partition_of_the_paper():
    r1 = RobotCapability("R1", {F3}, [0.0, 0.5, 0.6])
    r2 = RobotCapability("R2", {VAC}, [0.0, -0.5, 0.6])
    plan = plan_tasks(case_study_three(), [r1, r2])
    assert [t.label for t in plan.plan["R1"]] == ["service_plug", "busbar", "cable"]
    assert sorted(t.id for t in plan.plan["R2"]) == ["leaf_cell_1", "leaf_cell_2", "leaf_cell_3"]
    assert plan.unassigned == ()
    for name, robot in (("R1", r1), ("R2", r2)):
        assert all(t.tool in robot.tools for t in plan.plan[name])


def test_no_capable_robot_is_unassigned_with_reason():
    r1 = RobotCapability("R1", {F3}, [0, 0, 0])
    plan = plan_tasks(case_study_three(), [r1])
    assert sorted(u.id for u in plan.unassigned) == ["leaf_cell_1", "leaf_cell_2", "leaf_cell_3"]
    reason = plan.unassigned[0].reason
    assert "'vacuum_gripper'" in reason and "R1" in reason
    d = plan.to_dict()
    assert {u["id"] for u in d["unassigned"]} == {"leaf_cell_1", "leaf_cell_2", "leaf_cell_3"}
    assert all(u["reason"] for u in d["unassigned"])
    # the default table's priority gates: everything R1 has waits behind the leaf cells
    assert set(plan.blocked()) == {"service_plug_1", "busbar_1", "cable_1"}


def test_no_robots_at_all():
    plan = plan_tasks(case_study_three(), [])
    assert plan.plan == {}
    assert len(plan.unassigned) == 6
    assert "no robots" in plan.unassigned[0].reason


def test_shared_tool_goes_to_the_nearer_robot():
    """Robots at x=0 and x=1, screws at 0.1, 0.2, 0.9 (hand-worked in allocate's rule)."""
    table = LookupTable.default()
    tasks = build_tasks([Detection("screw", pose(x, 0)) for x in (0.1, 0.9, 0.2)], table).tasks
    a = RobotCapability("a", {F3}, [0, 0, 0])
    b = RobotCapability("b", {F3}, [1, 0, 0])
    alloc = allocate(priority_sort(tasks), [a, b])
    got = {
        name: sorted(round(float(t.position[0]), 3) for t in ts)
        for name, ts in alloc.assigned.items()
    }
    assert got == {"a": [0.1, 0.2], "b": [0.9]}


def test_shared_tool_balances_by_accumulated_travel():
    """Both robots at the origin, four screws on the unit circle: a nearest-robot rule would
    give all four to the first robot; accumulated travel splits them two and two."""
    table = LookupTable.default()
    pts = [(1, 0), (0, 1), (-1, 0), (0, -1)]
    tasks = build_tasks([Detection("screw", pose(x, y)) for x, y in pts], table).tasks
    a = RobotCapability("a", {F3}, [0, 0, 0])
    b = RobotCapability("b", {F3, VAC}, [0, 0, 0])
    alloc = allocate(priority_sort(tasks), [a, b])
    got = {
        name: sorted((round(float(t.position[0])), round(float(t.position[1]))) for t in ts)
        for name, ts in alloc.assigned.items()
    }
    # hand-worked: a takes (-1,0); b (0,-1); tie 2.414 -> a takes (0,1); b takes (1,0)
    assert got == {"a": [(-1, 0), (0, 1)], "b": [(0, -1), (1, 0)]}


def test_accumulated_travel_hands_work_to_the_far_robot():
    """a at x=0, b at x=10, screws at 1..6. Nearest-from-cursor alone gives a all six (each
    next screw 1 m away versus 4 m for b). Accumulated travel: a's cost for its k-th screw is
    k; b's for screw 6 is 4; so a takes 1-4, b takes 6 (L=4), then 5 ties at 5 m and goes to
    b, which has fewer tasks."""
    table = LookupTable.default()
    tasks = build_tasks([Detection("screw", pose(x, 0)) for x in range(1, 7)], table).tasks
    a = RobotCapability("a", {F3}, [0, 0, 0])
    b = RobotCapability("b", {F3}, [10, 0, 0])
    alloc = allocate(priority_sort(tasks), [a, b])
    got = {
        name: sorted(round(float(t.position[0])) for t in ts) for name, ts in alloc.assigned.items()
    }
    assert got == {"a": [1, 2, 3, 4], "b": [5, 6]}


def test_robot_validation():
    with pytest.raises(ValueError, match="unique"):
        allocate(
            [], [RobotCapability("a", {F3}, [0, 0, 0]), RobotCapability("a", {VAC}, [0, 0, 0])]
        )
    with pytest.raises(ValueError, match="3 finite"):
        RobotCapability("a", {F3}, [0, 0])
    with pytest.raises(ValueError, match="string"):
        RobotCapability("a", F3, [0, 0, 0])  # type: ignore[arg-type]
    r = RobotCapability.from_pose("a", [F3], pose(1, 2, 3))
    assert list(r.ee_position) == [1, 2, 3]
