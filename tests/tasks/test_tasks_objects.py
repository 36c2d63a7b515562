"""Stage 1: detections -> tasks with stable ids; unknown classes skipped, never a crash."""

from __future__ import annotations

import numpy as np
import pytest

from takeapart.errors import UserError
from takeapart.perception.detection import Detection
from takeapart.tasks.lookup import LookupTable
from takeapart.tasks.objects import TaskState, build_tasks


def pose(x: float, y: float, z: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def test_ids_follow_position_order_not_input_order(rng):
    table = LookupTable.default()
    dets = [
        Detection("leaf_cell", pose(0.3, 0.0)),
        Detection("cable", pose(0.9, 0.1)),
        Detection("leaf_cell", pose(0.1, 0.5)),
        Detection("leaf_cell", pose(0.1, 0.2)),
        Detection("cable", pose(0.2, 0.1)),
    ]
    expected = {
        "leaf_cell_1": (0.1, 0.2),
        "leaf_cell_2": (0.1, 0.5),
        "leaf_cell_3": (0.3, 0.0),
        "cable_1": (0.2, 0.1),
        "cable_2": (0.9, 0.1),
    }
    for _ in range(5):
        shuffled = [dets[i] for i in rng.permutation(len(dets))]
        scene = build_tasks(shuffled, table)
        got = {t.id: tuple(np.round(t.position[:2], 6)) for t in scene.tasks}
        assert got == expected
    t = next(t for t in scene.tasks if t.id == "leaf_cell_1")
    assert (t.priority, t.tool, t.state) == (2, "vacuum_gripper", TaskState.PENDING)


def test_next_number_continues_ids():
    scene = build_tasks(
        [Detection("cable", pose(0, 0)), Detection("cable", pose(1, 0))],
        LookupTable.default(),
        next_number={"cable": 4},
    )
    assert [t.id for t in scene.tasks] == ["cable_4", "cable_5"]


def test_unknown_class_is_skipped_with_reason():
    scene = build_tasks(
        [Detection("cable", pose(0, 0)), Detection("bolt", pose(0.5, 0.5, 0.1))],
        LookupTable.default(),
    )
    assert [t.id for t in scene.tasks] == ["cable_1"]
    assert len(scene.skipped) == 1
    s = scene.skipped[0]
    assert s.label == "bolt" and "not in the lookup table" in s.reason
    assert s.position == (0.5, 0.5, 0.1) and s.index == 1
    assert s.to_dict()["label"] == "bolt"


def test_unknown_class_is_an_error_when_strict():
    with pytest.raises(UserError, match="'bolt' is not in the lookup table"):
        build_tasks([Detection("bolt", pose(0, 0))], LookupTable.default(), strict=True)


def test_malformed_pose_is_skipped_not_a_crash():
    bad = np.eye(4)
    bad[0, 3] = np.nan
    scene = build_tasks(
        [
            Detection("cable", bad),
            Detection("cable", np.eye(3)),
            Detection("cable", pose(0.1, 0)),
        ],
        LookupTable.default(),
    )
    assert [t.id for t in scene.tasks] == ["cable_1"]
    reasons = sorted(s.reason for s in scene.skipped)
    assert reasons == ["pose has non-finite entries", "pose has shape (3, 3), expected (4, 4)"]


def test_component_classes_are_eq2():
    scene = build_tasks(
        [
            Detection("leaf_cell", pose(0.1, 0)),
            Detection("cable", pose(0.5, 0)),
            Detection("leaf_cell", pose(0.2, 0)),
        ],
        LookupTable.default(),
    )
    classes = scene.classes()
    assert [(c.label, c.n, c.tool, c.state) for c in classes] == [
        ("leaf_cell", 2, "vacuum_gripper", TaskState.PENDING),
        ("cable", 1, "three_finger_gripper", TaskState.PENDING),
    ]
    assert [p[0, 3] for p in classes[0].poses] == [0.1, 0.2]


def test_task_pose_is_a_read_only_copy():
    T = pose(0.1, 0.2)
    scene = build_tasks([Detection("cable", T)], LookupTable.default())
    T[0, 3] = 9.0
    task = scene.tasks[0]
    assert task.position[0] == 0.1
    with pytest.raises(ValueError):
        task.T_world_obj[0, 3] = 1.0
