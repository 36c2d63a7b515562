"""The cell file: the built-in cell loads; a broken file names the file, field and problem."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from takeapart.config.schema import DEFAULT_CELL
from takeapart.errors import ConfigError
from takeapart.world.cell import Cell


@pytest.fixture(scope="module")
def cell():
    return Cell.load()


def test_builtin_cell(cell):
    assert [r.name for r in cell.robots] == ["r1", "r2"]
    assert [r.tool.name for r in cell.robots] == ["three_finger_gripper", "vacuum_gripper"]
    ids = {c.id for c in cell.components}
    assert {"cable_1", "busbar_1", "service_plug_1", "leaf_cell_1", "leaf_cell_2"} <= ids
    assert "screw_1" not in ids  # in the model, switched off
    assert any(c.id == "screw_1" and not c.enabled for c in cell.all_components)
    assert len(cell.cameras) == 1 and all(r.camera is not None for r in cell.robots)


def test_observation_pose_puts_the_camera_where_asked(cell):
    for r in cell.robots:
        T = r.kinematics.frame_pose(r.observation, "camera_link")
        np.testing.assert_allclose(T, r.observation_camera_pose, atol=1e-6)


def _write(tmp_path: Path, mutate) -> Path:
    data = yaml.safe_load(DEFAULT_CELL.read_text())
    mutate(data)
    p = tmp_path / "cell.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


@pytest.mark.parametrize(
    ("mutate", "field", "words"),
    [
        (
            lambda d: d["robots"][1].__setitem__("tool", "suction_cup"),
            "robots[1].tool",
            "unknown tool",
        ),
        (lambda d: d["robots"][0].pop("home"), "robots[0].home", "missing"),
        (
            lambda d: d["robots"][0]["base"].__setitem__("xyz", [0, 0]),
            "robots[0].base.xyz",
            "at least 3",
        ),
        (
            lambda d: d["pack"]["components"][2].__setitem__("size", [0.2, -0.3, 0.03]),
            "pack.components[2].size",
            "> 0",
        ),
        (
            lambda d: d["pack"]["components"].append(dict(d["pack"]["components"][0])),
            "pack",
            "duplicate component id",
        ),
        (lambda d: d["robots"][0].__setitem__("colour", 1), "robots[0].colour", "unknown field"),
        (
            lambda d: d["robots"][0].__setitem__("home", [0, 0, 4.0, 0, 0, 0]),
            "robots[0].home",
            "joint limits",
        ),
        (
            lambda d: d["robots"][0]["observation"].__setitem__("camera_position", [3.0, 0, 1.0]),
            "robots[0].observation",
            "reach",
        ),
    ],
)
def test_broken_cell_file_names_file_and_field(tmp_path, mutate, field, words):
    p = _write(tmp_path, mutate)
    with pytest.raises(ConfigError) as info:
        Cell.load(p)
    msg = str(info.value)
    assert str(p) in msg
    assert f"'{field}'" in msg
    assert words in msg


def test_yaml_syntax_error_gives_line(tmp_path):
    p = tmp_path / "broken.yaml"
    p.write_text("robots: [\n")
    with pytest.raises(ConfigError, match=r"broken.yaml: line 2"):
        Cell.load(p)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        Cell.load(tmp_path / "nope.yaml")
