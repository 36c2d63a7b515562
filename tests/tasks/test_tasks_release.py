"""Part 7: the release rule, sequential (the paper) and concurrent."""

from __future__ import annotations

import numpy as np
import pytest

from takeapart.errors import ConfigError
from takeapart.perception.detection import Detection
from takeapart.tasks.allocation import RobotCapability
from takeapart.tasks.lookup import LookupRow, LookupTable
from takeapart.tasks.objects import TaskState
from takeapart.tasks.planner import plan_tasks
from takeapart.tasks.policy import Concurrency, ReleasePolicy

P, IP, C = TaskState.PENDING, TaskState.IN_PROGRESS, TaskState.COMPLETED
F3, VAC = "three_finger_gripper", "vacuum_gripper"
SEQ = ReleasePolicy(Concurrency.SEQUENTIAL, True)
CONC = ReleasePolicy(Concurrency.CONCURRENT, False)
CONC_GATED = ReleasePolicy(Concurrency.CONCURRENT, True)


def det(label: str, x: float, y: float = 0.0, z: float = 0.0) -> Detection:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return Detection(label, T)


def scene():
    return [
        det("screw", 0.50, 0.10),
        det("screw", 0.50, -0.10),
        det("leaf_cell", 0.60, -0.20),
        det("leaf_cell", 0.60, 0.20),
        det("service_plug", 0.50, 0.35),
        det("cable", 0.40, 0.30),
    ]


ROBOTS = [
    RobotCapability("R1", {F3}, [0.0, 0.5, 0.5]),
    RobotCapability("R2", {VAC}, [0.0, -0.5, 0.5]),
]


def decisions(policy, states=None):
    plan = plan_tasks(scene(), ROBOTS, policy=policy)
    return plan, {r: d.task_id for r, d in plan.release(states).items()}


@pytest.mark.parametrize("policy", [SEQ, CONC, CONC_GATED])
def test_screws_gate_the_leaf_cells_in_every_mode(policy):
    plan, got = decisions(policy)
    assert got["R1"] in {"screw_1", "screw_2"}
    assert got["R2"] is None
    d = plan.release()["R2"]
    assert set(d.waiting_for) == {"screw_1", "screw_2"}
    assert "waits for" in d.reason


def test_sequential_is_one_at_a_time_in_table_order():
    screws_done = {"screw_1": C, "screw_2": C}
    _, got = decisions(SEQ, {"screw_1": IP})
    assert got == {"R1": None, "R2": None}  # R1 is busy, R2 may not work meanwhile
    _, got = decisions(SEQ, screws_done)
    assert got["R2"] in {"leaf_cell_1", "leaf_cell_2"} and got["R1"] is None
    _, got = decisions(SEQ, {**screws_done, "leaf_cell_1": C, "leaf_cell_2": C})
    assert got == {"R1": "service_plug_1", "R2": None}


def test_concurrent_lets_both_work_where_precedence_allows():
    screws_done = {"screw_1": C, "screw_2": C}
    _, got = decisions(CONC, screws_done)
    assert got["R1"] == "service_plug_1"
    assert got["R2"] in {"leaf_cell_1", "leaf_cell_2"}
    # while R2 works on a leaf cell, R1 is still released
    plan, got = decisions(CONC, {**screws_done, "leaf_cell_1": IP})
    assert got == {"R1": "service_plug_1", "R2": None}
    assert plan.release({**screws_done, "leaf_cell_1": IP})["R2"].reason == "busy with leaf_cell_1"


def test_concurrent_with_priority_gates_keeps_table_order_across_robots():
    screws_done = {"screw_1": C, "screw_2": C}
    plan, got = decisions(CONC_GATED, screws_done)
    assert got["R1"] is None and got["R2"] is not None
    assert set(plan.release(screws_done)["R1"].waiting_for) == {"leaf_cell_1", "leaf_cell_2"}


def test_a_waiting_robot_takes_another_released_task():
    """R1's nearest task c waits for R2's a; R1 takes b of the same level instead."""
    table = LookupTable(
        (
            LookupRow("a", 1, VAC),
            LookupRow("b", 2, F3),
            LookupRow("c", 2, F3, after=("a",)),
        ),
        release=CONC,
    )
    robots = [RobotCapability("R1", {F3}, [0, 0, 0]), RobotCapability("R2", {VAC}, [1, 1, 0])]
    plan = plan_tasks([det("c", 0.1), det("b", 0.5), det("a", 1.0, 1.0)], robots, table)
    assert plan.order("R1") == ("c_1", "b_1")  # 0.1 + 0.4 beats 0.5 + 0.4
    dec = plan.release()
    assert dec["R1"].task_id == "b_1" and dec["R2"].task_id == "a_1"
    assert dec["R1"].to_dict()["task_id"] == "b_1"
    # with a done, c is next for R1
    assert plan.release({"a_1": C, "b_1": C})["R1"].task_id == "c_1"
    # sequential: only the earliest (priority 1: a) starts
    dets = [det("c", 0.1), det("b", 0.5), det("a", 1.0, 1.0)]
    seq = plan_tasks(dets, robots, table, policy=SEQ).release()
    assert seq["R2"].task_id == "a_1" and seq["R1"].task_id is None
    assert seq["R1"].reason == "waits for a_1"  # priority gates: b waits for a
    ungated = ReleasePolicy(Concurrency.SEQUENTIAL, False)
    seq = plan_tasks(dets, robots, table, policy=ungated).release()
    assert seq["R2"].task_id == "a_1" and seq["R1"].task_id is None  # b is released, but
    assert seq["R1"].reason == "sequential: R2 goes first with a_1"  # one at a time


def test_priority_order_holds_within_one_list_without_gates():
    """R1 has a (priority 1, after x of R2) and b (priority 2). Without priority gates b has no
    dependency across robots, but it is behind a in R1's own list, so R1 waits."""
    table = LookupTable(
        (
            LookupRow("x", 1, VAC),
            LookupRow("a", 1, F3, after=("x",)),
            LookupRow("b", 2, F3),
        ),
        release=CONC,
    )
    robots = [RobotCapability("R1", {F3}, [0, 0, 0]), RobotCapability("R2", {VAC}, [1, 1, 0])]
    plan = plan_tasks([det("a", 0.5), det("b", 0.1), det("x", 1.0, 1.0)], robots, table)
    assert plan.order("R1") == ("a_1", "b_1")
    dec = plan.release()
    assert dec["R1"].task_id is None and dec["R1"].waiting_for == ("x_1",)
    assert dec["R2"].task_id == "x_1"
    assert plan.release({"x_1": C})["R1"].task_id == "a_1"
    assert plan.release({"x_1": C, "a_1": IP})["R1"].task_id is None


def test_nothing_left():
    plan = plan_tasks([], ROBOTS)
    assert all(
        d.task_id is None and d.reason == "nothing left to do" for d in plan.release().values()
    )


def test_policy_from_mapping():
    assert ReleasePolicy.from_mapping({"concurrency": "concurrent"}) == ReleasePolicy(
        Concurrency.CONCURRENT, True
    )
    assert ReleasePolicy.from_mapping(None) == ReleasePolicy.paper()
    with pytest.raises(ConfigError, match="release.concurrency"):
        ReleasePolicy.from_mapping({"concurrency": 2}, source="cell.yaml")
    with pytest.raises(ConfigError, match="expected a mapping"):
        ReleasePolicy.from_mapping("sequential", source="cell.yaml")
