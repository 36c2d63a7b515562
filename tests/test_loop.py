"""The closed loop end to end on the built-in cell: perception (YOLOv8-seg on ONNX, depth
fusion), the task book, planning and reactive execution of one pick-carry-place."""

import json

import numpy as np
import pytest

from takeapart.loop import DisassemblyLoop
from takeapart.world.cell import Cell


def test_first_object_is_picked_placed_and_confirmed():
    loop = DisassemblyLoop(Cell.load(), planner="gmm", seed=0, count_planning_time=False)
    try:
        res = loop.run(max_tasks=1)
    finally:
        loop.close()
    # the table's order: battery modules first (vacuum gripper, r2), the nearest one first
    assert res["objects"][0]["robot"] == "r2"
    assert res["objects"][0]["label"] == "leaf_cell"
    assert res["objects"][0]["status"] == "done", res["failed"]
    # completion confirmed by the re-scan: removed from the pack, seen at the drop-off
    assert res["objects"][0]["id"] in res["completed"]
    assert res["collisions"] == 0
    assert res["objects"][0]["path_length_m"] > 0.5
    assert res["makespan_s"] > 0


@pytest.mark.slow
def test_case_study_three_completes_all_six_objects(tmp_path):
    from takeapart.cli import run

    code = run(["run", "--reproducible", "--out", str(tmp_path), "--json"])
    res = json.loads((tmp_path / "results.json").read_text())
    assert code == 0, res["failed"]
    assert sorted(res["completed"]) == [
        "busbar_1",
        "cable_1",
        "leaf_cell_1",
        "leaf_cell_2",
        "leaf_cell_3",
        "service_plug_1",
    ]
    assert res["collisions"] == 0
    assert res["failed"] == []
    assert {o["robot"] for o in res["objects"] if o["label"] == "leaf_cell"} == {"r2"}
    assert {o["robot"] for o in res["objects"] if o["label"] != "leaf_cell"} == {"r1"}


def test_goal_policies_pick_a_valid_branch_of_the_pose():
    """nearest: the branch nearest the start (the GMM-informed planner's goal); sampled: a
    valid branch at random (MoveIt's pose goal, the default planner's), reproducible from
    the seed; both reach the same TCP pose."""
    from takeapart.planning.queries import pick_goal

    cell = Cell.load()
    r2 = cell.robot("r2")
    T = pick_goal(cell.component("leaf_cell_1"))
    picks = {}
    for planner in ("gmm", "default"):
        for seed in (0, 1, 2, 3):
            loop = DisassemblyLoop(cell, planner=planner, seed=seed, record=False)
            try:
                assert loop.goal_ik == {"gmm": "nearest", "default": "sampled"}[planner]
                q = loop._goal_q("r2", T, r2.observation)
                again = DisassemblyLoop(cell, planner=planner, seed=seed, record=False)
                assert (again._goal_q("r2", T, r2.observation) == q).all()
                again.close()
                assert float(loop.ex.robots["r2"].fast.distances_batch(q).d_total[0]) > 0.02
            finally:
                loop.close()
            np.testing.assert_allclose(r2.kinematics.fk(q), T, atol=1e-6)
            picks[(planner, seed)] = q
    nearest = r2.ik.solve_nearest(T, r2.observation)
    assert all((picks[("gmm", s)] == nearest).all() for s in range(4))
    # over four seeds the sampled goals are not all the nearest branch
    assert any((picks[("default", s)] != nearest).any() for s in range(4))
    with pytest.raises(ValueError, match="goal_ik"):
        DisassemblyLoop(cell, goal_ik="far", record=False)
