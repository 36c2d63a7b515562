"""The makespan-aware allocation (`allocation_time`) against the paper's distance cost, on
cases worked by hand, and the same partition as the paper's where the tools are disjoint."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.tasks.allocation import RobotCapability, allocate
from takeapart.tasks.allocation_time import HANDLING_S, TCP_SPEED_MPS, allocate_by_time, task_time
from takeapart.tasks.objects import Task

F3, VAC = "three_finger_gripper", "vacuum_gripper"


def task(i: int, x: float, y: float = 0.0, tool: str = F3, label: str = "cable") -> Task:
    T = np.eye(4)
    T[:3, 3] = (x, y, 0.0)
    return Task(f"{label}_{i}", label, 1, tool, T)


def test_task_time_by_hand():
    r = RobotCapability("A", {F3}, [0.0, 0.0, 0.0], places={"cable": np.array([0.0, 1.0, 0.0])})
    t = task(1, 1.0)
    trip = 1.0 + np.sqrt(2.0) + 1.0  # home -> part -> drop-off -> home
    assert task_time(t, r) == pytest.approx(trip / TCP_SPEED_MPS + HANDLING_S)
    busy = RobotCapability("B", {F3}, [0.0, 0.0, 0.0], busy_s=5.0)
    assert busy.busy_s == 5.0


def test_work_near_one_robot_is_shared_when_that_finishes_sooner():
    """Four parts 0.1-0.4 m from A, 1.6-1.9 m from B (both with the tool). Distance cost:
    A's accumulated travel (0.4 m) never reaches B's first trip (1.6 m): A gets all four,
    finishing at 8.4 + 8.8 + 9.2 + 9.6 = 36 s. By time: A takes 0.1 (8.4 s); then B with 0.4
    (14.4 s) beats A with 0.2 (17.2 s); then A with 0.2 (17.2) and 0.3 (26.4) beat B
    (14.4 + 14.8 = 29.2): A 0.1, 0.2, 0.3 and B 0.4, done by 26.4 s."""
    robots = [RobotCapability("A", {F3}, [0.0, 0, 0]), RobotCapability("B", {F3}, [2.0, 0, 0])]
    tasks = [task(i, x) for i, x in enumerate([0.1, 0.2, 0.3, 0.4], start=1)]
    by_distance = allocate(tasks, robots).assigned
    assert [t.id for t in by_distance["A"]] == ["cable_1", "cable_2", "cable_3", "cable_4"]
    by_time = allocate_by_time(tasks, robots).assigned
    assert sorted(t.id for t in by_time["A"]) == ["cable_1", "cable_2", "cable_3"]
    assert [t.id for t in by_time["B"]] == ["cable_4"]


def test_a_busy_robot_is_given_less():
    robots = [RobotCapability("A", {F3}, [0.0, 0, 0], busy_s=100.0),
              RobotCapability("B", {F3}, [2.0, 0, 0])]  # fmt: skip
    got = allocate_by_time([task(1, 0.1), task(2, 0.2)], robots).assigned
    assert got["A"] == () and len(got["B"]) == 2


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.floats(-1, 1), st.floats(-1, 1)), max_size=8))
def test_with_disjoint_tools_it_is_the_paper_s_partition(raw):
    robots = [RobotCapability("A", {F3}, [-0.8, 0, 0.5]),
              RobotCapability("B", {VAC}, [0.8, 0, 0.5])]  # fmt: skip
    tasks = [task(i, x, y, F3 if f else VAC, "cable" if f else "leaf_cell")
             for i, (f, x, y) in enumerate(raw)]  # fmt: skip
    a, b = allocate(tasks, robots), allocate_by_time(tasks, robots)
    for name in ("A", "B"):
        assert {t.id for t in a.assigned[name]} == {t.id for t in b.assigned[name]}
