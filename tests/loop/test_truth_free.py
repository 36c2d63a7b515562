"""Completion judged by perception alone: the loop runs on a world whose truth it cannot read
(`SimRuntime.seal`: every access to the world raises), and a part the gripper loses on the way
is found by the next scan and taken again. The tests read the truth afterwards, to judge."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np

from takeapart.loop import DisassemblyLoop
from takeapart.sim.runtime import SimRuntime

from .cells import cell_with

SRC = Path(__file__).resolve().parents[2] / "src" / "takeapart"


def _loop(cell, loop_cls=DisassemblyLoop, **kw):
    rt = SimRuntime(cell, q0={r.name: r.observation for r in cell.robots})
    loop = loop_cls(cell, planner="gmm", seed=0, count_planning_time=False, runtime=rt, **kw)
    return loop, rt


def _on_its_dropoff(cell, rt, cid: str) -> bool:
    label = next(c.label for c in cell.components if c.id == cid)
    return cell.dropoffs[label].contains_xy(rt.sim.body_pose(cid)[:3, 3])


def test_the_loop_completes_a_job_on_a_world_that_hides_its_truth(tmp_path):
    cell = cell_with(tmp_path, {"leaf_cell_1": {}})
    loop, rt = _loop(cell, record=False, max_extra_scans=0)
    try:
        rt.seal()  # from here every look at the world's truth raises TruthSealed
        res = loop.run(max_tasks=3)
        rt._sealed = False  # the test judges with the truth
        assert res["completed"] == ["leaf_cell_1"], res["failed"]
        assert res["collisions"] == 0
        assert _on_its_dropoff(cell, rt, "leaf_cell_1")
    finally:
        loop.close()


def test_no_loop_module_reaches_for_the_world():
    """Only the runtime's interfaces: no `.sim`, no body poses, no world-side attach."""
    banned = {"sim", "body_pose", "set_body_pose", "attached", "allow_contact"}
    for path in sorted(SRC.glob("loop*.py")) + sorted((SRC / "execution").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute):
                assert node.attr not in banned, f"{path.name}:{node.lineno} uses .{node.attr}"


class DropsOnce(DisassemblyLoop):
    """The gripper loses the part 0.1 s into its first carry to the drop-off (a fault the
    world injects: the part falls straight down, here back into the pack's tray)."""

    dropped_at: np.ndarray | None = None

    def _move_to_pose(self, robot, T, q_ref, label, stage, rec, unreachable):
        if stage == "place" and self.dropped_at is None:
            t_drop = self.ex.t + 0.1

            def hook(ex, robot=robot):
                if self.dropped_at is None and ex.t >= t_drop:
                    part = self.runtime.grippers[robot].drop()
                    self.dropped_at = self.runtime.sim.body_pose(part)[:3, 3].copy()

            self.ex.step_hooks.append(hook)
        super()._move_to_pose(robot, T, q_ref, label, stage, rec, unreachable)


def test_a_part_dropped_on_the_way_is_found_by_the_next_scan_and_taken_again(tmp_path):
    cell = cell_with(tmp_path, {"leaf_cell_1": {}})
    loop, rt = _loop(cell, loop_cls=DropsOnce, max_extra_scans=2)
    try:
        res = loop.run(max_tasks=4)
        kinds = [e["kind"] for e in loop.recording()["events"]]
        assert loop.dropped_at is not None
        attempts = [o for o in res["objects"] if o["id"] == "leaf_cell_1"]
        assert attempts[0]["status"] == "failed" and "part lost" in attempts[0]["reason"]
        assert "part_lost" in kinds
        # found again where it fell, and taken from there: done, and truly on its drop-off
        assert attempts[-1]["status"] == "done"
        assert res["completed"] == ["leaf_cell_1"], res["failed"]
        assert res["collisions"] == 0
        assert _on_its_dropoff(cell, rt, "leaf_cell_1")
    finally:
        loop.close()


class OutageAtConfirmation(DisassemblyLoop):
    """The fixed cameras return nothing for 3 s from the moment the first drop-off is to be
    confirmed (an outage that ends)."""

    out_from: float | None = None

    def _confirmed_at_destination(self):
        if self.out_from is None:
            self.out_from = self.runtime.t
            for cam in self.runtime.cameras.values():
                cam.fail = lambda: self.out_from <= self.runtime.t < self.out_from + 3.0
        return super()._confirmed_at_destination()


def test_an_outage_at_the_confirmation_is_waited_out_and_the_part_confirmed(tmp_path):
    cell = cell_with(tmp_path, {"leaf_cell_1": {}})
    loop, rt = _loop(cell, loop_cls=OutageAtConfirmation, max_extra_scans=0)
    try:
        res = loop.run(max_tasks=2)
        events = loop.recording()["events"]
    finally:
        loop.close()
    waits = [e for e in events if e["kind"] == "confirm_wait"]
    assert waits, "the confirmation waited for the camera"
    # a bounded back-off: waits of 0.5, 1, 2 s ... until the camera is back after 3 s
    assert sum(float(e["detail"].rsplit(": ", 1)[1].rstrip(" s")) for e in waits) >= 3.0
    assert res["completed"] == ["leaf_cell_1"] and res["collisions"] == 0
    assert not any(e["kind"] == "not_confirmed" for e in events)


class FirstPlacementHidden(DisassemblyLoop):
    """Every camera that could confirm the first part set down sees something in front of its
    top face (an arm standing there through the whole back-off): it goes unconfirmed, although
    it lies on its slot."""

    hidden: str | None = None

    def _placement_verdicts(self, boxes):
        from takeapart.perception.placement_check import TopFaceEvidence

        out = super()._placement_verdicts(boxes)
        for i in boxes:
            self.hidden = self.hidden or i
            if i == self.hidden:
                out[i] = ("unknown", TopFaceEvidence(0, 0, occluded=20))
        return out


def test_a_slot_whose_part_went_unconfirmed_is_kept_from_the_next_part(tmp_path):
    """The part may lie there all the same: the next part of its class goes elsewhere (before,
    the retry's failure gave the slot back, and a random cell's second busbar was set down
    onto the first: 23 contacts)."""
    cell = cell_with(tmp_path, {"leaf_cell_1": {}, "leaf_cell_2": {}})
    loop, rt = _loop(cell, loop_cls=FirstPlacementHidden, record=False, max_extra_scans=0)
    try:
        res = loop.run(max_tasks=4)
        assert loop.hidden is not None
        first = loop.cell_ids[loop.hidden]  # the model's ids, for the world's truth
        other = "leaf_cell_2" if first == "leaf_cell_1" else "leaf_cell_1"
        assert [loop.cell_ids[i] for i in res["completed"]] == [other], res["failed"]
        assert res["collisions"] == 0
        # both truly on the drop-off area, side by side: apart by more than a module's width
        a, b = (rt.sim.body_pose(c)[:3, 3] for c in (first, other))
        assert _on_its_dropoff(cell, rt, first) and _on_its_dropoff(cell, rt, other)
        assert np.linalg.norm(a[:2] - b[:2]) > 0.2
    finally:
        loop.close()
