"""The data set turns and shifts the whole pack per image (issue 19: any yaw) and puts
unlabelled distractors in the scene: the tray, the parts and their screws move as one rigid
body, the camera looks where the pack now is, the distractors stay off the parts and out of the
labels, every other draw of the image stays what it is on the cell's own pose without
distractors, and 0 / 0 / 0 is that scene."""

from __future__ import annotations

import math

import numpy as np
import pytest
from tests.cli.helpers import takeapart

from takeapart.errors import UserError
from takeapart.perception.dataset import DatasetConfig, SceneRandomizer
from takeapart.perception.scene_randomizer import _footprint, _overlap
from takeapart.world.cell import Cell, tray_boxes

SMALL = {"count": 8, "seed": 21, "width": 160, "height": 120}


def _yaw(T: np.ndarray) -> float:
    return math.atan2(T[1, 0], T[0, 0])


@pytest.fixture(scope="module")
def drawn():
    cell = Cell.load()
    turned, still = [], []
    with SceneRandomizer(DatasetConfig(**SMALL), cell=cell) as scene:
        for i in range(6):
            s = scene.sample(SMALL["seed"], i)
            tray = {n: scene.sim.body_pose(n) for n, _ in scene._tray}
            others = {n: (scene.sim.body_pose(n), size) for n, size in scene._distractors}
            turned.append((s, tray, others))
    flat = DatasetConfig(**SMALL, pack_yaw_deg=0.0, pack_shift_m=0.0, max_distractors=0)
    with SceneRandomizer(flat, cell=cell) as scene:
        for i in range(6):
            still.append(scene.sample(SMALL["seed"], i))
        moved_tray = [n for n, _ in scene._tray if n in scene.sim.moved]
        assert scene._distractors == [] and not any("distractor" in n for n in scene.sim._bodies)
    return cell, turned, still, moved_tray


def test_the_pack_moves_as_one_body_inside_its_turned_tray(drawn):
    cell, turned, _, _ = drawn
    tray = cell.spec.pack.tray
    inner = np.array(tray.size[:2]) / 2.0 - tray.wall
    lo, hi = np.array(tray.center[:2]) - inner, np.array(tray.center[:2]) + inner
    T0 = {b.name: b.T_world_box for b in tray_boxes(tray, T_world_pack=cell.T_world_pack)}
    checked = 0
    for s, tray_now, _ in turned:
        D = s.T_world_pack @ np.linalg.inv(cell.T_world_pack)
        for name, T in tray_now.items():  # the tray's five boxes by the same motion
            assert np.allclose(T, D @ T0[name], atol=1e-6), name
        for inst in s.instances:  # every labelled part lies in the turned tray
            local = np.linalg.solve(s.T_world_pack, inst.T_world_obj[:, 3])[:2]
            assert np.all(local >= lo - 1e-6) and np.all(local <= hi + 1e-6), inst.body
            checked += 1
        # the camera looks at the moved pack (its axis meets the table near its centre)
        eye, z = s.frame.T_world_camera[:3, 3], s.frame.T_world_camera[:3, 2]
        hit = eye + z * (-eye[2] / z[2])
        centre = s.T_world_pack @ np.array([*tray.center[:2], 0.0, 1.0])
        assert np.linalg.norm(hit[:2] - centre[:2]) < 0.3
    assert checked >= 10
    yaws = np.degrees([_yaw(s.T_world_pack) for s, _, _ in turned])
    shifts = [np.linalg.norm(s.T_world_pack[:2, 3] - cell.T_world_pack[:2, 3])
              for s, _, _ in turned]  # fmt: skip
    assert np.ptp(yaws) > 90.0 and max(shifts) <= 0.1 * math.sqrt(2) + 1e-9


def test_the_turn_has_its_own_stream_and_zero_is_the_cells_pose(drawn):
    cell, turned, still, moved_tray = drawn
    for (s, _, _), f in zip(turned, still, strict=True):
        # the same robot, parts, screws and light: only the pack's pose differs
        assert (s.robot, s.present, s.light_direction) == (f.robot, f.present, f.light_direction)
        assert not np.allclose(s.T_world_pack, cell.T_world_pack)
        assert np.array_equal(f.T_world_pack, cell.T_world_pack)
    assert moved_tray == []  # 0 / 0 never moves the tray from where the cell put it


def test_distractors_stand_off_the_parts_and_out_of_the_labels(drawn):
    _, turned, _, _ = drawn
    placed = seen = 0
    for s, _, others in turned:
        assert not any(i.body.startswith("distractor") for i in s.instances)
        parts = [_footprint(i.T_world_obj, np.asarray(i.size)) for i in s.instances]
        for _name, (T, size) in others.items():
            if T[2, 3] < -1.0:  # parked
                continue
            placed += 1
            assert not any(_overlap(_footprint(T, size), q) for q in parts)
        in_view = {s.frame.labels[j] for j in np.unique(s.frame.segmentation) if j >= 0}
        seen += any(n.startswith("distractor") for n in in_view)
    assert placed >= 3 and seen >= 1


OUT_OF_RANGE = [("pack_yaw_deg", 181.0), ("pack_shift_m", -0.1), ("pack_shift_m", 0.5),
                ("max_distractors", 7)]  # fmt: skip


@pytest.mark.parametrize("field,value", OUT_OF_RANGE)
def test_a_turn_out_of_range_is_refused_by_name(field, value):
    flag = {"max_distractors": "--distractors"}.get(field, "--" + field.replace("_", "-"))
    with pytest.raises(UserError, match=flag):
        DatasetConfig(**{field: value})


def test_the_command_refuses_it_and_writes_nothing(tmp_path):
    out = tmp_path / "data"
    r = takeapart("detector", "dataset", "--out", str(out), "--count", "2",
                  "--pack-yaw-deg", "270")  # fmt: skip
    assert r.rc == 2 and r.err_lines == [
        "takeapart: error: dataset: --pack-yaw-deg 270.0: expected 0 to 180"
    ]
    assert not out.exists()
