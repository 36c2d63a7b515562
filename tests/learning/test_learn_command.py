"""`takeapart learn`: trains one model per (robot, stage), prints the BIC table, saves."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from takeapart.commands import learn as learn_cmd
from takeapart.errors import UserError
from takeapart.learning.demos import save_csv, save_npz
from takeapart.learning.store import ModelStore
from takeapart.learning.synthetic import synthetic_demos


@pytest.fixture(scope="module")
def demo_files(tmp_path_factory) -> list[Path]:
    root = tmp_path_factory.mktemp("demos")
    rng = np.random.default_rng(8)
    a = synthetic_demos(5, rng, robot="ur10e_1", stage="pick", n_samples=50)
    b = synthetic_demos(4, rng, robot="ur10e_2", stage="place", n_samples=50)
    c = synthetic_demos(2, rng, robot="ur10e_1", stage="pick", n_samples=50)
    c = [type(d)(d.robot, d.stage, d.t, d.T_base_ee, *d.frames, name=f"extra{i}")
         for i, d in enumerate(c)]
    return [save_npz(root / "ab.npz", a + b), save_csv(root / "c.csv", c)]


def app() -> typer.Typer:
    a = typer.Typer(pretty_exceptions_enable=False)
    learn_cmd.register(a)

    @a.callback()
    def _root() -> None:  # keep `learn` a sub-command
        pass

    return a


def invoke(args: list[str]):
    return CliRunner().invoke(app(), args)


def test_learn_json_trains_one_model_per_robot_and_stage(tmp_path: Path, demo_files) -> None:
    out = tmp_path / "store"
    res = invoke(["learn", "--demos", str(demo_files[0]), str(demo_files[1]), "--out", str(out),
                  "--k-min", "2", "--k-max", "4", "--seed", "3", "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    models = {(m["robot"], m["stage"]): m for m in doc["models"]}
    assert set(models) == {("ur10e_1", "pick"), ("ur10e_2", "place")}
    m = models[("ur10e_1", "pick")]
    assert m["n_demos"] == 7  # 5 from the NPZ + 2 from the CSV
    assert set(m["bic"]) == {"2", "3", "4"}
    assert m["components"] == int(min(m["bic"], key=lambda k: m["bic"][k]))
    store = ModelStore(out)
    got = store.get("ur10e_1", "pick")
    assert Path(m["path"]) == store.path_for("ur10e_1", "pick")
    assert got.components == m["components"]
    assert sorted(got.training.sources) == sorted(str(f) for f in demo_files)


def test_learn_fixed_components_and_table_output(tmp_path: Path, demo_files) -> None:
    res = invoke(["learn", "--demos", str(demo_files[0]), "--out", str(tmp_path),
                  "--components", "3"])
    assert res.exit_code == 0, res.output
    assert "BIC" in res.stdout and "chosen" in res.stdout and "ur10e_2" in res.stdout
    assert ModelStore(tmp_path).get("ur10e_2", "place").components == 3


def test_learn_bad_input_is_a_user_error(tmp_path: Path, demo_files) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("not a demo file\n")
    for args, what in [
        (["learn", "--demos", str(bad), "--out", str(tmp_path)], "format line"),
        (["learn", "--out", str(tmp_path)], "--demos"),
        (["learn", "--demos", str(demo_files[0])], "--out"),
        (["learn", "--demos", str(demo_files[0]), "--out", str(tmp_path), "--components",
          "0"], "--components"),
        (["learn", "--demos", str(demo_files[0]), "--out", str(tmp_path), "--components",
          "100000"], "out of range"),
    ]:
        res = invoke(args)
        assert isinstance(res.exception, UserError), (args, res.output)
        assert what in str(res.exception)
