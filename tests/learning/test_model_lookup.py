"""Models for new cells: a robot's model is looked up by its name, then by its arm model and
tool, so every UR10e carrying a shipped model's tool reuses it wherever it stands; a robot
with none is an error at start, or with the fallback a stand-in built from its own cell."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import yaml

from takeapart.errors import UserError
from takeapart.learning.store import MODELS_ENV, ModelStore, packaged_store
from takeapart.planning import guidance
from takeapart.planning.guidance import check_models, choose_model, fallback_model
from takeapart.world.cell import Cell

DEFAULT = Path(str(resources.files("takeapart"))) / "config" / "default_cell.yaml"


def cell_file(tmp: Path, edit, name: str = "cell.yaml") -> Cell:
    d = yaml.safe_load(DEFAULT.read_text())
    edit(d)
    path = tmp / name
    path.write_text(yaml.safe_dump(d, sort_keys=False))
    return Cell.load(path)


def third_robot(d: dict) -> None:
    """A third UR10e with a vacuum gripper behind the pack, named like nothing shipped."""
    d["name"] = "three_ur10e"
    d["robots"].append({
        "name": "helper", "model": "ur10e", "tool": "vacuum_gripper",
        "base": {"xyz": [0.0, 1.05, 0.0], "rpy": [0.0, 0.0, -1.5707963]},
        "home": [3.14159, -1.5708, 1.5708, -1.5708, -1.5708, 0.0],
    })


def swapped_tools(d: dict) -> None:
    """r1 carries the vacuum gripper now, r2 the fingers."""
    d["robots"][0]["tool"], d["robots"][1]["tool"] = "vacuum_gripper", "three_finger_gripper"


def test_shipped_models_are_keyed_by_arm_model_and_tool() -> None:
    keys = {(e.robot, e.stage) for e in packaged_store().list()}
    assert keys == {(f"ur10e.{t}", s) for t in ("three_finger_gripper", "vacuum_gripper")
                    for s in ("pick", "place")}


def test_every_robot_of_the_cell_finds_the_model_of_its_tool(tmp_path: Path) -> None:
    cell = cell_file(tmp_path, third_robot)
    src = check_models(cell, allow_fallback=False)
    assert set(src) == {f"{r}/{s}" for r in ("r1", "r2", "helper") for s in ("pick", "place")}
    for r in cell.robots:
        for s in ("pick", "place"):
            assert Path(src[f"{r.name}/{s}"]).name == f"ur10e.{r.tool.name}.{s}.tpgmm.json"


def test_the_tool_decides_not_the_robot_name(tmp_path: Path) -> None:
    cell = cell_file(tmp_path, swapped_tools)
    src = check_models(cell, allow_fallback=False)
    assert Path(src["r1/pick"]).name == "ur10e.vacuum_gripper.pick.tpgmm.json"
    assert Path(src["r2/place"]).name == "ur10e.three_finger_gripper.place.tpgmm.json"


def test_a_robots_own_model_comes_first_on_the_search_path(tmp_path, monkeypatch) -> None:
    """A model trained for robot `helper` (as `takeapart learn` names it) in a --models folder
    wins over the shipped one for its tool; the other robots keep the shipped ones."""
    cell = cell_file(tmp_path, third_robot)
    shipped = packaged_store().get("ur10e.vacuum_gripper", "pick")
    own = ModelStore(tmp_path / "models")
    own.put("helper", "pick", shipped.model, shipped.bic, shipped.training)
    monkeypatch.setenv(MODELS_ENV, str(own.root))
    src = check_models(cell, allow_fallback=False)
    assert src["helper/pick"] == str(own.path_for("helper", "pick"))
    assert "data/models" in src["helper/place"] and "data/models" in src["r2/pick"]


def test_a_robot_with_no_model_is_an_error_at_start_naming_it(tmp_path: Path) -> None:
    empty = ModelStore(tmp_path / "empty")
    cell = cell_file(tmp_path, third_robot)
    with pytest.raises(UserError) as e:
        check_models(cell, empty, allow_fallback=False)
    msg = str(e.value)
    assert "robot 'r1'" in msg and "r1.pick then ur10e.three_finger_gripper.pick" in msg
    assert "takeapart demos --config" in msg and "--allow-fallback-model" in msg


def test_the_fallback_works_for_any_cell_from_its_own_pack(tmp_path: Path) -> None:
    cell = cell_file(tmp_path, third_robot)
    empty = ModelStore(tmp_path / "empty")
    src = check_models(cell, empty, allow_fallback=True)
    assert all(v.startswith(guidance.FALLBACK_SOURCE) for v in src.values())
    m = choose_model(cell, "helper", "pick", empty, allow_fallback=True).model
    assert m.n_components == 5 and np.all(np.isfinite(m.means))


def test_the_fallback_follows_the_cells_content_not_its_name(tmp_path: Path) -> None:
    """Two cells with the same name, the second with its pack's parts 0.25 m further along
    y: the pick region moves with them and the stand-ins differ (cached by content)."""

    def shifted(d: dict) -> None:
        for c in d["pack"]["components"]:
            c["center"][1] += 0.25

    a = Cell.load()
    b = cell_file(tmp_path, shifted)
    assert a.name == b.name
    lo_a, hi_a = guidance._pack_region(a)
    lo_b, hi_b = guidance._pack_region(b)
    assert np.allclose(lo_b - lo_a, [0, 0.25, 0]) and np.allclose(hi_b - hi_a, [0, 0.25, 0])
    ma, mb = fallback_model(a, "r1", "pick"), fallback_model(b, "r1", "pick")
    assert not np.allclose(ma.means, mb.means)
    assert fallback_model(a, "r1", "pick") is ma  # cached


def test_a_model_file_may_hold_a_generic_key(tmp_path: Path) -> None:
    shipped = packaged_store().get("ur10e.vacuum_gripper", "place")
    store = ModelStore(tmp_path)
    path = store.put("ur10e.vacuum_gripper", "place", shipped.model, shipped.bic)
    assert json.loads(path.read_text())["robot"] == "ur10e.vacuum_gripper"
    with pytest.raises(UserError, match="robot name"):
        store.put("a.b.c", "place", shipped.model, shipped.bic)
