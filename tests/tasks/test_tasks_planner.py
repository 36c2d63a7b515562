"""`plan_tasks(...).to_dict()`: the JSON of `takeapart tasks --json`."""

from __future__ import annotations

import json

import numpy as np
import pytest

from takeapart.errors import UserError
from takeapart.perception.detection import Detection
from takeapart.tasks.allocation import RobotCapability
from takeapart.tasks.lookup import LookupTable
from takeapart.tasks.planner import plan_tasks
from takeapart.tasks.state import TaskBook

F3, VAC = "three_finger_gripper", "vacuum_gripper"


def det(label: str, x: float, y: float = 0.0, z: float = 0.0) -> Detection:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return Detection(label, T)


ROBOTS = [
    RobotCapability("R1", {F3}, [0.0, 0.0, 0.0]),
    RobotCapability("R2", {VAC}, [1.0, 0.0, 0.0]),
]


def test_json_shape_and_numbers():
    dets = [det("cable", 0.3), det("busbar", 0.0, 0.4), det("leaf_cell", 1.0, 0.3), det("xx", 5)]
    d = plan_tasks(dets, ROBOTS).to_dict()
    text = json.dumps(d, allow_nan=False)
    d = json.loads(text)
    assert list(d["plan"]) == ["R1", "R2"]
    for entries in d["plan"].values():
        for e in entries:
            assert {"id", "label", "priority", "tool", "cost_m"} <= set(e)
    r1 = d["plan"]["R1"]
    assert [e["id"] for e in r1] == ["busbar_1", "cable_1"]  # priority 4 before 5
    assert [e["cost_m"] for e in r1] == pytest.approx([0.4, 0.5])  # 0 -> (0,.4) -> (.3,0)
    assert [e["priority"] for e in r1] == [4, 5]
    assert d["plan"]["R2"] == [
        {
            "id": "leaf_cell_1",
            "label": "leaf_cell",
            "priority": 2,
            "tool": VAC,
            "cost_m": pytest.approx(0.3),
            "robot": "R2",
            "position": [1.0, 0.3, 0.0],
            "depends_on": [],
        }
    ]
    assert r1[0]["depends_on"] == ["leaf_cell_1"]  # the default table gates by priority
    assert d["unassigned"] == []
    assert [s["label"] for s in d["skipped"]] == ["xx"]
    assert d["cost_m"] == {"R1": pytest.approx(0.9), "R2": pytest.approx(0.3)}
    assert d["release"] == {"concurrency": "sequential", "priority_gates": True,
                            "list_order": True}  # fmt: skip
    assert d["robots"][1] == {"name": "R2", "tools": [VAC], "ee_position": [1.0, 0.0, 0.0]}
    assert d["in_progress"] == [] and d["completed"] == [] and d["blocked"] == []


def test_detections_and_book_give_the_same_plan():
    dets = [det("cable", 0.3), det("cable", -0.2), det("leaf_cell", 1.0, 0.3)]
    a = plan_tasks(dets, ROBOTS).to_dict()
    b = plan_tasks(TaskBook.from_detections(dets), ROBOTS).to_dict()
    assert a == b


def test_strict_flag():
    with pytest.raises(UserError, match="xx"):
        plan_tasks([det("xx", 0)], ROBOTS, strict=True)


def test_blocked_is_reported():
    """No vacuum gripper: the leaf cell is unassigned and, by the table's `after`, nothing
    behind it can ever start; with priority gates the 3F tasks behind it are blocked too."""
    dets = [det("screw", 0.1), det("leaf_cell", 0.5), det("cable", 0.3)]
    plan = plan_tasks(dets, ROBOTS[:1])
    assert [u.id for u in plan.unassigned] == ["leaf_cell_1"]
    assert plan.blocked() == {"cable_1": ("leaf_cell_1",)}
    assert plan.to_dict()["blocked"] == [{"id": "cable_1", "waits_for": ["leaf_cell_1"]}]
    table = LookupTable.default()
    ungated = table.with_release(table.release.__class__(table.release.concurrency, False))
    assert plan_tasks(dets, ROBOTS[:1], ungated).blocked() == {}


def test_exact_max_is_passed_through():
    xs = [0.7, -0.3, 0.1, 0.5, -0.1, 0.3]
    dets = [det("cable", x) for x in xs]
    exact = plan_tasks(dets, ROBOTS[:1], exact_max=8)
    heur = plan_tasks(dets, ROBOTS[:1], exact_max=2)
    assert exact.cost_m("R1") == pytest.approx(0.3 + 1.0)  # left to -0.3, then to 0.7
    assert heur.cost_m("R1") >= exact.cost_m("R1") - 1e-9
