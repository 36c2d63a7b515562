"""The loop on small hand-made cells: drop-off slots planned once per area (a full area is an
error before anything moves; the parts set down never overlap), every part of the cell model
accounted for (`never detected`), and a set-down stopped by an obstacle that ends with a
reason while the next task still runs. The simulator's truth is read here, by the tests, to
judge; the loop never reads it."""

from __future__ import annotations

import numpy as np
import pytest

from takeapart.loop import DisassemblyLoop
from takeapart.world.cell import Box
from takeapart.world.obstacles import ScriptedObstacle
from takeapart.world.transforms import pose

from .cells import cell_with

LEAF = {"label": "leaf_cell", "size": [0.22, 0.30, 0.035], "color": [0.72, 0.74, 0.78]}


def _footprint(T: np.ndarray, size: np.ndarray) -> np.ndarray:
    """(4, 2) world xy corners of a box lying flat."""
    h = np.asarray(size[:2]) / 2
    local = np.array([[-h[0], -h[1]], [h[0], -h[1]], [h[0], h[1]], [-h[0], h[1]]])
    return T[:2, 3] + local @ T[:2, :2].T


def _gap(a: np.ndarray, b: np.ndarray) -> float:
    """Largest separation of two convex polygons along their edge normals (< 0: overlap)."""
    best = -np.inf
    for poly in (a, b):
        for i in range(len(poly)):
            e = poly[(i + 1) % len(poly)] - poly[i]
            n = np.array([-e[1], e[0]]) / np.linalg.norm(e)
            pa, pb = a @ n, b @ n
            best = max(best, pb.min() - pa.max(), pa.min() - pb.max())
    return float(best)


def _run(cell, **kw):
    loop = DisassemblyLoop(cell, planner="gmm", seed=0, count_planning_time=False, **kw)
    try:
        res = loop.run(max_tasks=6)
    except BaseException:
        loop.close()
        raise
    return loop, res


def test_four_modules_in_an_area_for_three_fail_before_anything_moves(tmp_path):
    xs = (-0.375, -0.125, 0.125, 0.375)
    keep = {f"leaf_cell_{i + 1}": {"center": [x, 0.12, 0.0275]} for i, x in enumerate(xs[:3])}
    extra = [{"id": "leaf_cell_4", **LEAF, "center": [xs[3], 0.12, 0.0275]}]
    cell = cell_with(tmp_path, keep, extra, tray={"size": [1.10, 0.62, 0.10]})
    loop, res = _run(cell)
    try:
        q0 = {r.name: r.observation for r in cell.robots}
        poses0 = {c.id: c.T_world_part for c in cell.components}
        # nothing moved: no motion commanded, the arms and the parts where they were
        assert loop.ex.records == []
        for r in cell.robots:
            np.testing.assert_allclose(
                loop.runtime.sim.joint_positions(r.name), q0[r.name], atol=1e-6
            )
        for cid, T in poses0.items():
            np.testing.assert_allclose(loop.runtime.sim.body_pose(cid)[:3, 3], T[:3, 3], atol=1e-6)
    finally:
        loop.close()
    assert res["completed"] == []
    reasons = {f["cell_id"]: f["reason"] for f in res["failed"]}
    assert set(reasons) == {"leaf_cell_1", "leaf_cell_2", "leaf_cell_3", "leaf_cell_4"}
    for why in reasons.values():
        assert "drop-off 'leaf_cell'" in why and "holds 3 parts" in why and "4 must go" in why
    assert res["collisions"] == 0


@pytest.mark.slow
def test_parts_set_down_side_by_side_in_the_planned_slots(tmp_path):
    # two modules named against the book's order; an area that holds exactly two, turned
    keep = {"leaf_cell_1": {"id": "module_b"}, "leaf_cell_2": {"id": "module_a"}}
    area = {"center": [0.31, -0.575, 0.0], "size": [0.50, 0.32]}
    cell = cell_with(tmp_path, keep, dropoffs={"leaf_cell": area})
    loop, res = _run(cell, max_extra_scans=0)
    try:
        placed = {o["cell_id"]: loop.runtime.sim.body_pose(o["cell_id"]) for o in res["objects"]}
        sizes = {c.id: c.size for c in cell.components}
        slots = [sl.center for _, sl in loop.slot_of.values()]
    finally:
        loop.close()
    assert res["failed"] == [], res["failed"]
    assert res["collisions"] == 0
    assert sorted(res["completed"]) == ["leaf_cell_1", "leaf_cell_2"]
    # each object record names the model's part it stands for (matched by position)
    ids = {o["id"]: o["cell_id"] for o in res["objects"]}
    assert ids == {"leaf_cell_1": "module_b", "leaf_cell_2": "module_a"}
    assert np.linalg.norm(np.subtract(*slots)[:2]) > 0.2  # two slots, not one
    feet = {cid: _footprint(T, sizes[cid]) for cid, T in placed.items()}
    lo = np.array(area["center"][:2]) - np.array(area["size"]) / 2
    hi = np.array(area["center"][:2]) + np.array(area["size"]) / 2
    for cid, f in feet.items():
        # in the area (a few mm for the drop from the gripper), on the table, long side
        # along the area's y (the only way two fit): set down with the slot's yaw
        assert np.all(f >= lo - 0.01) and np.all(f <= hi + 0.01), (cid, f)
        # over the table, lower than the other module's top: not stacked (the world has no
        # gravity: a part stays at the height it is let go of, 3 cm above the surface)
        bottom = placed[cid][2, 3] - 0.035 / 2
        assert -0.003 < bottom < 0.035, (cid, bottom)
        long_axis = placed[cid][:2, 1]  # the module's 0.30 m side is its y
        assert abs(long_axis[1]) > np.cos(np.radians(5)), (cid, long_axis)
    assert _gap(feet["module_a"], feet["module_b"]) > 0.01


def test_a_part_outside_every_view_is_reported_never_detected(tmp_path):
    # the only part of the model lies on the floor in a corner of the cell: no camera sees it
    keep = {"busbar_1": {"center": [-1.8, 1.8, -0.796]}}
    cell = cell_with(tmp_path, keep)
    loop, res = _run(cell, max_extra_scans=1)
    try:
        kinds = [e["kind"] for e in loop.recording()["events"]]
    finally:
        loop.close()
    assert {"id": "busbar_1", "reason": "never detected", "cell_id": "busbar_1"} in res["failed"]
    # another viewpoint was tried before it was given up, and the arm came back
    assert res["extra_scans"] == 1
    assert "viewpoint" in kinds and "rescan" in kinds
    assert res["collisions"] == 0


@pytest.mark.slow
def test_a_set_down_blocked_by_an_obstacle_ends_and_the_next_task_runs(tmp_path):
    cell = cell_with(tmp_path, {"leaf_cell_1": {}, "leaf_cell_2": {}})

    class Blocked(DisassemblyLoop):
        blocked = False

        def _move_to_pose(self, robot, T, q_ref, label, stage, rec, unreachable):
            super()._move_to_pose(robot, T, q_ref, label, stage, rec, unreachable)
            if stage == "place" and not self.blocked:
                # something is put in the slot while the arm is above it, and localised: a
                # box in the world and in every planning scene (the monitor's exact view)
                self.blocked = True
                p = np.asarray(T[:3, 3], float).copy()
                p[2] = 0.05
                box = Box("blocker", pose(p), np.array([0.12, 0.12, 0.10]))
                ob = ScriptedObstacle(box, np.array([0.0, 1.0]), np.array([p, p]))
                self.runtime.add_obstacle(ob)
                self.ex.set_known_objects(self.ex.known_boxes + [box])

    loop = Blocked(cell, planner="gmm", seed=0, count_planning_time=False, max_extra_scans=0)
    try:
        res = loop.run(max_tasks=4)
        q_end = {r.name: loop.ex.robots[r.name].controller.q.copy() for r in cell.robots}
        kinds = [e["kind"] for e in loop.recording()["events"]]
    finally:
        loop.close()
    first, then = res["objects"][0], res["objects"][1:]
    # the set-down was stopped (never pushed into the box), retried from higher up, and then
    # finished in another slot planned against the map, or failed with the monitor's reason
    assert "straight_retry" in kinds
    if first["status"] == "done":
        assert "slot_blocked" in kinds
    else:
        assert first["reason"].startswith("straight motion:"), first["reason"]
    # the arm got back, and the next task ran and was done
    assert then and then[0]["id"] != first["id"] and then[0]["status"] == "done", res["objects"]
    assert res["collisions"] == 0
    for r in cell.robots:  # every arm back at its observation pose
        np.testing.assert_allclose(q_end[r.name], r.observation, atol=1e-3)
    assert res["collisions"] == 0
