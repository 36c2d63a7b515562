"""The closed loop end to end on the built-in cell: perception (YOLOv8-seg on ONNX, depth
fusion), the task book, planning and reactive execution of one pick-carry-place."""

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
