"""The command line as a user meets it: JSON on stdout, files written, clear errors."""

import json

import numpy as np
from PIL import Image

from takeapart.cli import run


def _json(capsys):
    out = capsys.readouterr().out
    return json.loads(out)


def test_cell_json_and_images(tmp_path, capsys):
    assert run(["cell", "--json", "--out", str(tmp_path)]) == 0
    d = _json(capsys)
    assert {r["name"]: r["tool"] for r in d["robots"]} == {
        "r1": "three_finger_gripper",
        "r2": "vacuum_gripper",
    }
    assert {c["kind"] for c in d["cameras"]} == {"eye_in_hand_rgbd", "eye_to_hand_depth"}
    assert len(d["cameras"]) == 3
    assert all(d["checks"].values()), d["check_details"]
    assert {"id", "label"} <= set(d["components"][0])
    for cam in ("r1_wrist_camera", "r2_wrist_camera", "fixed_depth_camera"):
        for kind in ("rgb", "depth", "segmentation"):
            img = np.asarray(Image.open(tmp_path / f"{cam}_{kind}.png"))
            assert img.ndim == 3 and img.shape[2] == 3
            assert img.std() > 5  # not a blank picture
    seg = np.asarray(Image.open(tmp_path / "r1_wrist_camera_segmentation.png")).reshape(-1, 3)
    assert len(np.unique(seg, axis=0)) >= 8  # one colour per component, tray part, table
    assert json.loads((tmp_path / "cell.json").read_text())["name"] == d["name"]
    assert (tmp_path / "r1.urdf").read_text().startswith("<?xml")


def test_cell_bad_file_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "cell.yaml"
    bad.write_text("robots: []\npack: {tray: {center: [0,0,0], size: [1,1,0.1]}, components: []}\n")
    out = tmp_path / "out"
    assert run(["cell", "--config", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "'robots'" in err
    assert "Traceback" not in err
    assert not out.exists()  # nothing half written


def test_tasks_json_follows_table_one(capsys):
    assert run(["tasks", "--json"]) == 0
    d = _json(capsys)
    r1 = [t["label"] for t in d["plan"]["r1"]]
    r2 = [t["label"] for t in d["plan"]["r2"]]
    assert r1 == ["service_plug", "busbar", "cable"]
    assert r2 == ["leaf_cell"] * 3
    assert all(t["tool"] == "vacuum_gripper" for t in d["plan"]["r2"])
    assert all(t["cost_m"] > 0 for t in d["plan"]["r1"] + d["plan"]["r2"])
    assert d["unassigned"] == []


def test_unknown_command_is_a_usage_error(capsys):
    assert run(["no-such-command"]) == 2
