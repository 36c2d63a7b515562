"""`list_order: false` (the concurrent schedule): a robot's own priorities order its choice
but do not gate it, and `released_tasks` lists every task a robot may start, worked by hand."""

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
from takeapart.tasks.release import release, released_tasks

P, IP, C = TaskState.PENDING, TaskState.IN_PROGRESS, TaskState.COMPLETED
F3, VAC = "three_finger_gripper", "vacuum_gripper"
FREE = ReleasePolicy(Concurrency.CONCURRENT, priority_gates=False, list_order=False)
ORDERED = ReleasePolicy(Concurrency.CONCURRENT, priority_gates=False, list_order=True)


def det(label: str, x: float, y: float = 0.0) -> Detection:
    T = np.eye(4)
    T[:3, 3] = (x, y, 0.0)
    return Detection(label, T)


def the_plan(policy: ReleasePolicy):
    """R1 (fingers): a (priority 1, after x of R2), then b (priority 2), then c (priority 3,
    held by nothing). R2 (vacuum): x (priority 1)."""
    table = LookupTable(
        (
            LookupRow("x", 1, VAC),
            LookupRow("a", 1, F3, after=("x",)),
            LookupRow("b", 2, F3),
            LookupRow("c", 3, F3),
        ),
        release=policy,
    )
    robots = [RobotCapability("R1", {F3}, [0, 0, 0]), RobotCapability("R2", {VAC}, [1, 1, 0])]
    dets = [det("a", 0.5), det("b", 0.1), det("c", 0.2), det("x", 1.0, 1.0)]
    return plan_tasks(dets, robots, table, policy=policy)


def test_with_list_order_the_robot_waits_behind_its_own_first_task():
    plan = the_plan(ORDERED)
    assert plan.order("R1") == ("a_1", "b_1", "c_1")
    assert release(plan)["R1"].task_id is None
    assert released_tasks(plan) == {"R1": (), "R2": ("x_1",)}


def test_without_it_the_robot_works_while_its_first_task_waits_for_another_robot():
    plan = the_plan(FREE)
    dec = release(plan)
    assert dec["R1"].task_id == "b_1" and dec["R2"].task_id == "x_1"
    assert released_tasks(plan) == {"R1": ("b_1", "c_1"), "R2": ("x_1",)}
    # x done: a is released again, first in R1's list (its priority orders the choice)
    assert release(plan, {"x_1": C})["R1"].task_id == "a_1"
    assert released_tasks(plan, {"x_1": C})["R1"] == ("a_1", "b_1", "c_1")
    # a busy robot is given nothing
    assert released_tasks(plan, {"x_1": C, "b_1": IP})["R1"] == ()
    # the table's precedence still gates: a waits for x whatever the list order
    assert "a_1" not in released_tasks(plan, {"b_1": C, "c_1": C})["R1"]


def test_list_order_reads_and_writes_with_the_policy():
    pol = ReleasePolicy.from_mapping({"concurrency": "concurrent", "list_order": False}, "t.yaml")
    assert pol == ReleasePolicy(Concurrency.CONCURRENT, True, False)
    assert pol.to_dict() == {"concurrency": "concurrent", "priority_gates": True,
                             "list_order": False}  # fmt: skip
    assert ReleasePolicy.from_mapping({}, "t.yaml").list_order is True
    with pytest.raises(ConfigError, match=r"t\.yaml.*release\.list_order.*true or false"):
        ReleasePolicy.from_mapping({"list_order": "no"}, "t.yaml")
