"""A task that no robot can do fails with the allocation's reason, and the job goes on
(`LoopSchedule._next_task`): under the paper's schedule an unassigned module held every
later class back, and the run ended with them 'left pending' (a random cell)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from takeapart.loop_schedule import LoopSchedule, schedule_policy
from takeapart.perception.detection import Detection
from takeapart.tasks.allocation import RobotCapability
from takeapart.tasks.lookup import LookupTable
from takeapart.tasks.state import TaskBook


def _pose(x, y, z=0.03):
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def test_an_unassigned_module_fails_and_the_cable_after_it_is_released():
    table = LookupTable.default()
    book = TaskBook.from_detections(
        [Detection("leaf_cell", _pose(0.4, 0.1)), Detection("cable", _pose(0.1, 0.0))], table
    )
    # the vacuum robot sets no module down (no free slot in its reach); the finger robot
    # does the cable
    vac = RobotCapability("v", {"vacuum_gripper"}, [0.8, 0, 0.5],
                          sets_down=lambda label: label != "leaf_cell")  # fmt: skip
    fin = RobotCapability("f", {"three_finger_gripper"}, [-0.8, 0, 0.5])
    events = []
    lp = LoopSchedule()
    lp.book, lp.table, lp.policy = book, table, schedule_policy("paper", table)
    lp.given_up, lp.failed, lp.cell_relations = {}, [], ()  # a cell without relations by id
    lp.cell = SimpleNamespace(robots=[SimpleNamespace(name="v"), SimpleNamespace(name="f")])
    lp._capabilities = lambda: [vac, fin]
    lp._event = lambda *a: events.append(a)
    module = next(o.id for o in book.objects if o.label == "leaf_cell")
    cable = next(o.id for o in book.objects if o.label == "cable")
    assert lp._next_task({}) == (cable, "f")
    assert [f["id"] for f in lp.failed] == [module]
    assert "no robot with tool 'vacuum_gripper'" in lp.failed[0]["reason"]
    assert "drop-off" in lp.failed[0]["reason"]
    assert events and events[0][1] == "unassigned"
