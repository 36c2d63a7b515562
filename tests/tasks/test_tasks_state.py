"""The closed loop: association across scans and the task state machine."""

from __future__ import annotations

import numpy as np
import pytest

from takeapart.errors import UserError
from takeapart.perception.detection import Detection
from takeapart.tasks.allocation import RobotCapability
from takeapart.tasks.association import smaller_view
from takeapart.tasks.lookup import LookupTable
from takeapart.tasks.objects import TaskState
from takeapart.tasks.planner import plan_tasks
from takeapart.tasks.state import TaskBook, TaskStateError

P, IP, C = TaskState.PENDING, TaskState.IN_PROGRESS, TaskState.COMPLETED
F3, VAC = "three_finger_gripper", "vacuum_gripper"


def pose(x: float, y: float, z: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def det(label: str, x: float, y: float = 0.0, z: float = 0.0) -> Detection:
    return Detection(label, pose(x, y, z))


SRC = (0.6, 0.0, 0.1)
DEST = pose(0.0, -0.8, 0.1)


def cell_book() -> TaskBook:
    return TaskBook.from_detections([det("leaf_cell", *SRC)], LookupTable.default())


def test_pending_in_progress_completed():
    book = cell_book()
    assert book.states() == {"leaf_cell_1": P}
    book = book.start("leaf_cell_1", "R2", T_world_dest=DEST)
    assert book.get("leaf_cell_1").state == IP and book.get("leaf_cell_1").robot == "R2"
    book = book.finish("leaf_cell_1")
    assert book.get("leaf_cell_1").state == IP  # finished, not yet confirmed
    book = book.update([det("leaf_cell", 0.0, -0.79, 0.1)])  # gone from source, at destination
    o = book.get("leaf_cell_1")
    assert o.state == C
    assert book.last_report.completed == ("leaf_cell_1",)
    steps = [(t.from_state, t.to_state, t.robot) for t in o.history]
    assert steps == [(P, IP, "R2"), (IP, C, "R2")]
    assert "destination" in o.history[-1].reason
    # the part keeps lying at its destination: it is not a new task, and it stays completed
    book = book.update([det("leaf_cell", 0.0, -0.8, 0.1)])
    assert book.ids == ("leaf_cell_1",)
    assert book.states() == {"leaf_cell_1": C}
    assert book.all_completed


@pytest.mark.parametrize("how", ["fail", "interrupt"])
def test_failed_or_interrupted_task_goes_back_to_pending(how):
    book = cell_book().start("leaf_cell_1", "R2", T_world_dest=DEST)
    book = getattr(book, how)("leaf_cell_1", f"{how} for the test")
    o = book.get("leaf_cell_1")
    assert o.state == P and o.robot is None and o.T_world_dest is None
    assert (o.history[-1].from_state, o.history[-1].to_state) == (IP, P)
    assert o.history[-1].reason == f"{how} for the test"
    assert o.history[-1].robot == "R2"
    # back in the queue: it can be started again
    assert book.start("leaf_cell_1", "R2").get("leaf_cell_1").state == IP


def test_finished_but_still_at_source_is_requeued():
    book = cell_book().start("leaf_cell_1", "R2", T_world_dest=DEST).finish("leaf_cell_1")
    book = book.update([det("leaf_cell", 0.61, 0.0, 0.1)])
    assert book.get("leaf_cell_1").state == P
    assert book.last_report.requeued == (("leaf_cell_1", "still at its source after the attempt"),)
    assert book.get("leaf_cell_1").position[0] == pytest.approx(0.61)


def test_missed_detection_of_in_progress_object_does_not_complete_it():
    book = cell_book().start("leaf_cell_1", "R2", T_world_dest=DEST)
    book = book.update([])  # the scan misses it: gone from source, but nothing at destination
    o = book.get("leaf_cell_1")
    assert o.state == IP and o.misses == 1
    assert book.last_report.completed == ()
    # once the robot reports the action done, a scan that still does not confirm requeues it
    book = book.finish("leaf_cell_1").update([])
    assert book.get("leaf_cell_1").state == P
    assert book.last_report.requeued == (("leaf_cell_1", "not confirmed at its destination"),)


def test_caller_confirmation_at_destination():
    book = cell_book().start("leaf_cell_1", "R2")  # no destination pose known
    book = book.update([], at_destination=["leaf_cell_1"])
    assert book.get("leaf_cell_1").state == C
    # confirmed at destination but still seen at the source: not completed
    book = cell_book().start("leaf_cell_1", "R2")
    book = book.update([det("leaf_cell", *SRC)], at_destination=["leaf_cell_1"])
    assert book.get("leaf_cell_1").state == IP


def test_invalid_transitions_raise_clear_errors():
    book = cell_book()
    with pytest.raises(TaskStateError, match="only an in_progress task can fail"):
        book.fail("leaf_cell_1")
    with pytest.raises(TaskStateError, match="only an in_progress task can finish"):
        book.finish("leaf_cell_1")
    with pytest.raises(TaskStateError, match="confirmed at its destination"):
        book.update([], at_destination=["leaf_cell_1"])
    started = book.start("leaf_cell_1", "R1")
    with pytest.raises(TaskStateError, match="in_progress by 'R1'"):
        started.start("leaf_cell_1", "R2")
    done = started.update([], at_destination=["leaf_cell_1"])
    with pytest.raises(TaskStateError, match="never done twice"):
        done.start("leaf_cell_1", "R2")
    with pytest.raises(TaskStateError, match="only an in_progress task can fail"):
        done.fail("leaf_cell_1")
    with pytest.raises(TaskStateError, match="unknown task id 'cable_9'.*leaf_cell_1"):
        book.start("cable_9", "R1")
    with pytest.raises(TaskStateError, match="robot"):
        book.start("leaf_cell_1", "")


def test_book_is_a_value():
    book = cell_book()
    started = book.start("leaf_cell_1", "R2")
    assert book.get("leaf_cell_1").state == P
    assert started.get("leaf_cell_1").state == IP


def test_missed_pending_object_is_kept_and_reassociated():
    table = LookupTable.default()
    book = TaskBook.from_detections([det("cable", 0.0), det("cable", 0.5)], table)
    assert book.ids == ("cable_1", "cable_2")
    book = book.update([det("cable", 0.5)])  # cable_1 is missed
    assert book.states() == {"cable_1": P, "cable_2": P}
    assert book.get("cable_1").misses == 1 and book.last_report.missed == ("cable_1",)
    plan = plan_tasks(book, [RobotCapability("R1", {F3}, [0, 0, 0])])
    assert sorted(plan.planned_ids) == ["cable_1", "cable_2"]  # not forgotten
    book = book.update([det("cable", 0.5), det("cable", 0.01)])  # it reappears, nudged
    assert book.ids == ("cable_1", "cable_2") and book.last_report.new == ()
    o = book.get("cable_1")
    assert o.misses == 0 and o.position[0] == pytest.approx(0.01)


def test_rescan_with_a_moved_pose_resorts():
    """From the origin: A at 0.30, B at -0.32: A first costs 0.30 + 0.62 = 0.92 < 0.94.
    A moves to 0.34 (inside the gate): B first costs 0.32 + 0.66 = 0.98 < 1.00."""
    robots = [RobotCapability("R1", {F3}, [0, 0, 0])]
    book = TaskBook.from_detections([det("cable", 0.30), det("cable", -0.32)])
    a = next(o.id for o in book.objects if o.position[0] > 0)
    b = next(o.id for o in book.objects if o.position[0] < 0)
    plan = plan_tasks(book, robots)
    assert plan.order("R1") == (a, b)
    assert plan.cost_m("R1") == pytest.approx(0.92)
    book = book.update([det("cable", -0.32), det("cable", 0.34)])
    plan = plan_tasks(book, robots)
    assert plan.order("R1") == (b, a)
    assert plan.cost_m("R1") == pytest.approx(0.98)


def test_completed_objects_drop_out_and_in_progress_are_not_replanned():
    robots = [RobotCapability("R1", {F3}, [0, 0, 0]), RobotCapability("R2", {VAC}, [0, 0, 0])]
    book = TaskBook.from_detections(
        [det("leaf_cell", 0.6), det("leaf_cell", 0.9), det("cable", 0.2)]
    )
    book = book.start("leaf_cell_1", "R2", T_world_dest=DEST)
    plan = plan_tasks(book, robots)
    assert plan.order("R2") == ("leaf_cell_2",)
    assert [(p.id, p.robot) for p in plan.in_progress] == [("leaf_cell_1", "R2")]
    assert "leaf_cell_1" in plan.plan["R1"][0].depends_on  # cable waits (priority gates)
    book = book.update([det("leaf_cell", 0.9), det("cable", 0.2), det("leaf_cell", 0, -0.8, 0.1)])
    plan = plan_tasks(book, robots)
    assert plan.completed == ("leaf_cell_1",)
    assert "leaf_cell_1" not in plan.planned_ids
    assert plan.to_dict()["completed"] == ["leaf_cell_1"]


def test_hungarian_beats_greedy_nearest():
    """Known at 0.00 and 0.04, seen at 0.035 and 0.075 (gate 0.05): greedy nearest would pair
    0.04-0.035 and leave 0.075 unmatched (0.075 m from 0.00); the assignment keeps both."""
    book = TaskBook.from_detections([det("screw", 0.0), det("screw", 0.04)])
    book = book.update([det("screw", 0.075), det("screw", 0.035)])
    assert book.ids == ("screw_1", "screw_2") and book.last_report.new == ()
    assert book.get("screw_1").position[0] == pytest.approx(0.035)
    assert book.get("screw_2").position[0] == pytest.approx(0.075)


def test_part_revealed_under_a_removed_one_is_new():
    book = cell_book().start("leaf_cell_1", "R2", T_world_dest=DEST)
    book = book.update([det("leaf_cell", 0.0, -0.8, 0.1)])
    assert book.get("leaf_cell_1").state == C
    # a second cell lies 4 cm below the first one's old source pose (inside the gate)
    book = book.update([det("leaf_cell", 0.6, 0.0, 0.06), det("leaf_cell", 0.0, -0.8, 0.1)])
    assert book.last_report.new == ("leaf_cell_2",)
    assert book.states() == {"leaf_cell_1": C, "leaf_cell_2": P}


def test_disturbed_object_is_found_again_further_away():
    book = TaskBook.from_detections([det("busbar", 0.4)])
    # without disturbance a 0.2 m jump is a new instance and the old one is missed
    jumped = book.update([det("busbar", 0.6)])
    assert jumped.ids == ("busbar_1", "busbar_2")
    assert jumped.get("busbar_1").misses == 1
    # after a failed attempt (it may have been knocked) the same jump keeps the id
    failed = book.start("busbar_1", "R1").fail("busbar_1", "dropped").update([det("busbar", 0.6)])
    assert failed.ids == ("busbar_1",)
    assert failed.get("busbar_1").position[0] == pytest.approx(0.6)
    assert not failed.get("busbar_1").disturbed


def test_ids_are_never_reused():
    book = cell_book().start("leaf_cell_1", "R2").update([], at_destination=["leaf_cell_1"])
    book = book.update([det("leaf_cell", 0.2, 0.3)])
    assert book.ids == ("leaf_cell_1", "leaf_cell_2")


def test_per_class_gate():
    book = TaskBook.from_detections(
        [det("screw", 0.0), det("cable", 1.0)], class_gate_m={"screw": 0.01}
    )
    book = book.update([det("screw", 0.02), det("cable", 1.02)])
    assert book.ids == ("screw_1", "cable_1", "screw_2")
    assert book.gate_for("screw") == 0.01 and book.gate_for("cable") == 0.05


def test_unknown_class_in_a_scan():
    book = cell_book().update([det("leaf_cell", *SRC), det("bolt", 0.1)])
    assert book.ids == ("leaf_cell_1",)
    assert [s.label for s in book.last_report.skipped] == ["bolt"]
    plan = plan_tasks(book, [RobotCapability("R2", {VAC}, [0, 0, 0])])
    assert [s["label"] for s in plan.to_dict()["skipped"]] == ["bolt"]
    with pytest.raises(UserError, match="bolt"):
        cell_book().update([det("bolt", 0.1)], strict=True)


def test_bad_gates():
    with pytest.raises(ValueError, match="gate_m"):
        TaskBook.empty(gate_m=0.0)
    with pytest.raises(ValueError, match="class_gate_m"):
        TaskBook.empty(class_gate_m={"screw": -1.0})


def test_assignment_is_gated_before_it_is_solved():
    """Known A (0.26, 0.27), B (0.17, 0.23); seen d1 (0.21, 0.25), d2 (0.08, 0.07). Ungated
    least-sum pairs A-d1 (0.054, outside the gate) with B-d2 (0.184): 0.238 < 0.314, and
    nothing would match. Gated, B-d1 (0.045) matches; A is missed and d2 is new."""
    book = TaskBook.from_detections([det("busbar", 0.26, 0.27), det("busbar", 0.17, 0.23)])
    b_id = next(o.id for o in book.objects if o.position[0] < 0.2)
    a_id = next(o.id for o in book.objects if o.position[0] > 0.2)
    book = book.update([det("busbar", 0.21, 0.25), det("busbar", 0.08, 0.07)])
    assert [m[0] for m in book.last_report.matched] == [b_id]
    assert book.last_report.missed == (a_id,)
    assert book.last_report.new == ("busbar_3",)
    assert book.get(b_id).position[:2] == pytest.approx([0.21, 0.25])


def test_a_part_lost_on_the_way_is_matched_again_within_its_search_gate():
    """A part the gripper lost is looked for around where it was lost (its search gate), far
    beyond the usual second-chance gate, and is then the same task again."""
    def det(x, y):
        T = np.eye(4)
        T[:3, 3] = [x, y, 0.05]
        return Detection("leaf_cell", T, extent=np.array([0.3, 0.22, 0.035]))

    book = TaskBook.empty(LookupTable.default()).update([det(0.0, 0.0)])
    tid = book.ids[0]
    book = book.start(tid, "a").fail(tid, "part lost", lost_at=[0.5, 0.0, 0.05], search_gate_m=0.6)
    assert book.get(tid).search_gate_m == 0.6
    found = book.update([det(0.9, 0.1)])  # 0.41 m from the loss point, 0.9 m from the source
    assert found.ids == (tid,) and found.get(tid).search_gate_m is None
    np.testing.assert_allclose(found.get(tid).position[:2], [0.9, 0.1])
    # beyond the search gate it is another part (a new instance), and the lost one stays lost
    far = book.update([det(1.5, 0.0)])
    assert len(far.ids) == 2 and far.get(tid).search_gate_m == 0.6


def test_a_smaller_view_of_a_pending_module_inside_the_gate_keeps_its_pose_and_size():
    """The measured case (occlusion trial 1776799330): a box over the busbar hid a third of
    leaf_cell_1 (0.30 x 0.22 m at (-0.26, 0.12)); the scan saw 0.221 x 0.205 m centred 5 cm
    off (4.5 cm here: inside the gate), and the module's pose and size were taken from it:
    the grasp then held it 5 cm off where the loop believed. A view under 0.8 of a side seen
    before is a piece: the pose and the extent are kept. A whole view moves it as before."""
    table = LookupTable.default()
    whole = Detection("leaf_cell", pose(-0.26, 0.12, 0.03), extent=(0.30, 0.22, 0.035))
    book = TaskBook.from_detections([whole], table)
    piece = Detection("leaf_cell", pose(-0.26, 0.165, 0.03), extent=(0.221, 0.205, 0.035))
    after = book.update([piece])
    o = after.get("leaf_cell_1")
    assert after.ids == ("leaf_cell_1",) and after.last_report.new == ()
    assert o.misses == 0 and o.last_seen_scan == after.scan
    assert o.position[:2] == pytest.approx([-0.26, 0.12])
    assert o.extent == pytest.approx((0.30, 0.22, 0.035))
    moved = Detection("leaf_cell", pose(-0.25, 0.15, 0.03), extent=(0.295, 0.218, 0.035))
    o = after.update([moved]).get("leaf_cell_1")
    assert o.position[:2] == pytest.approx([-0.25, 0.15])
    assert o.extent == pytest.approx((0.295, 0.218, 0.035))
    # the sides are compared sorted: a module turned 90 deg is not a piece of itself
    turned = Detection("leaf_cell", pose(-0.25, 0.13, 0.03), extent=(0.22, 0.30, 0.035))
    assert after.update([turned]).get("leaf_cell_1").position[:2] == pytest.approx([-0.25, 0.13])


@pytest.mark.parametrize(
    "seen,known,piece",
    [
        ((0.221, 0.205, 0.035), (0.30, 0.22, 0.035), True),  # 0.221 < 0.24
        ((0.30, 0.17, 0.035), (0.30, 0.22, 0.035), True),  # 0.17 < 0.176
        ((0.25, 0.18, 0.035), (0.30, 0.22, 0.035), False),  # both at or over 0.8
        ((0.22, 0.30, 0.035), (0.30, 0.22, 0.035), False),  # turned: sorted, the same
        ((0.40, 0.30, 0.035), (0.30, 0.22, 0.035), False),  # larger
        (None, (0.30, 0.22, 0.035), False),
        ((0.1, 0.1, 0.1), None, False),
    ],
)
def test_smaller_view_by_hand(seen, known, piece):
    assert smaller_view(seen, known) is piece


def test_a_piece_of_a_pending_module_seen_off_its_pose_is_that_module_not_a_new_one():
    """The measured case: an arm in front of leaf_cell_1 (at (-0.26, 0.12), 0.30 x 0.22 m)
    left a box of 0.18 x 0.16 m centred 5.4 cm off, outside the 5 cm gate: it became a second
    module, whose box stopped the first one's pick. Now it is the first one seen in part."""
    table = LookupTable.default()
    whole = Detection("leaf_cell", pose(-0.26, 0.12, 0.03), extent=(0.30, 0.22, 0.035))
    book = TaskBook.from_detections([whole], table)
    piece = Detection("leaf_cell", pose(-0.24, 0.07, 0.03), extent=(0.18, 0.16, 0.035))
    after = book.update([piece])
    assert after.ids == ("leaf_cell_1",) and after.last_report.new == ()
    o = after.get("leaf_cell_1")
    assert o.misses == 0 and o.position[:2] == pytest.approx([-0.26, 0.12])  # its pose kept
    # a module beside it (its centre off the footprint) is a new one
    beside = Detection("leaf_cell", pose(-0.26 + 0.26, 0.12, 0.03), extent=(0.30, 0.22, 0.035))
    assert book.update([beside]).ids == ("leaf_cell_1", "leaf_cell_2")
    # matched by its pose to a detection near it, a module takes no piece as well
    assert len(book.update([piece, det("leaf_cell", -0.30, 0.14, 0.03)]).ids) == 2
