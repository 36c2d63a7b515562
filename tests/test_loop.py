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
    """learned (the GMM-informed planner's goal): the branch its model's demonstrations ended
    on, here the nearest; moveit (the default planner's): every valid branch, in an order
    drawn from the seed; sampled: one valid branch at random; all reproducible from the seed,
    all at the same TCP pose."""
    from takeapart.planning import goals
    from takeapart.planning.queries import pick_goal

    cell = Cell.load()
    r2 = cell.robot("r2")
    T = pick_goal(cell.component("leaf_cell_1"))
    picks = {}
    for planner, goal_ik in (("gmm", "auto"), ("default", "auto"), ("default", "sampled")):
        for seed in (0, 1, 2, 3):
            loop = DisassemblyLoop(cell, planner=planner, seed=seed, record=False,
                                   goal_ik=goal_ik)  # fmt: skip
            try:
                want = {"gmm": "learned", "default": "moveit"}[planner]
                assert loop.goal_ik == (want if goal_ik == "auto" else goal_ik)
                q = loop._goal_q("r2", T, r2.observation, "pick")
                again = DisassemblyLoop(cell, planner=planner, seed=seed, record=False,
                                        goal_ik=goal_ik)  # fmt: skip
                assert (again._goal_q("r2", T, r2.observation, "pick") == q).all()
                again.close()
                Q = np.atleast_2d(q)
                assert (loop.ex.robots["r2"].fast.distances_batch(Q).d_total > 0.02).all()
                check = goals.SceneCheck(loop.ex.robots["r2"].fast)
                b = goals.branches(r2, check, T, r2.observation)
            finally:
                loop.close()
            for qi in Q:
                np.testing.assert_allclose(r2.kinematics.fk(qi), T, atol=1e-6)
            picks[(planner, goal_ik, seed)] = q
    nearest = r2.ik.solve_nearest(T, r2.observation)
    assert all((picks[("gmm", "auto", s)] == nearest).all() for s in range(4))
    # moveit: every valid branch, each once, in orders that differ between seeds
    sets = [picks[("default", "auto", s)] for s in range(4)]
    assert all(sorted(map(tuple, Q)) == sorted(map(tuple, b.q[b.valid])) for Q in sets)
    assert len(sets[0]) >= 2 and len({tuple(Q[0]) for Q in sets}) > 1
    # over four seeds the sampled goals are not all the nearest branch
    assert any((picks[("default", "sampled", s)] != nearest).any() for s in range(4))
    with pytest.raises(ValueError, match="goal_ik"):
        DisassemblyLoop(cell, goal_ik="far", record=False)
