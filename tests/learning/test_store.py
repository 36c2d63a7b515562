"""The model store: save -> load identity, lookup by (robot, stage), clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from takeapart.errors import UserError
from takeapart.learning.store import (
    FORMAT_VERSION,
    ModelFileError,
    ModelStore,
    load_model,
)
from takeapart.learning.synthetic import random_frames
from takeapart.learning.train import summarise


@pytest.fixture
def store(tmp_path: Path, trained, train_demos) -> ModelStore:
    model, table = trained
    s = ModelStore(tmp_path / "models")
    s.put("ur10e_1", "pick", model, table, summarise(train_demos, seed=5, sources=["x.npz"]))
    return s


def test_save_load_gives_identical_reproductions(store: ModelStore, trained) -> None:
    model, table = trained
    got = store.get("ur10e_1", "pick")
    np.testing.assert_array_equal(got.model.means, model.means)
    np.testing.assert_array_equal(got.model.covariances, model.covariances)
    np.testing.assert_array_equal(got.model.weights, model.weights)
    rng = np.random.default_rng(0)
    for _ in range(3):
        F = random_frames(rng)
        a, b = model.reproduce_poses(F), got.reproduce(F)
        np.testing.assert_array_equal(a.means, b.means)
        np.testing.assert_array_equal(a.covariances, b.covariances)
        qa, qb = got.region(F), got.region(F)
        np.testing.assert_array_equal(qa.sample(10, np.random.default_rng(1)),
                                      qb.sample(10, np.random.default_rng(1)))
    assert got.bic == table
    assert got.training is not None and got.training.n_demos == 12
    assert got.training.sources == ("x.npz",)


def test_list_and_lookup(store: ModelStore, trained) -> None:
    model, table = trained
    store.put("ur10e_2", "place", model, table)
    entries = store.list()
    assert [(e.robot, e.stage) for e in entries] == [("ur10e_1", "pick"), ("ur10e_2", "place")]
    assert store.get("ur10e_2", "place").training is None
    with pytest.raises(UserError, match=r"no model for robot 'ur10e_2', stage 'pick'.*"
                                        r"ur10e_1/pick, ur10e_2/place"):
        store.get("ur10e_2", "pick")
    with pytest.raises(UserError, match="stage 'grasp'"):
        store.get("ur10e_1", "grasp")
    assert ModelStore(store.root / "nowhere").list() == []


def test_file_is_documented_json(store: ModelStore) -> None:
    d = json.loads(store.path_for("ur10e_1", "pick").read_text())
    assert d["format"] == "takeapart.tpgmm" and d["version"] == FORMAT_VERSION
    assert (d["robot"], d["stage"]) == ("ur10e_1", "pick")
    k = d["components"]
    assert np.shape(d["means"]) == (k, 3, 4) and np.shape(d["covariances"]) == (k, 3, 4, 4)
    assert d["frames"] == ["start", "goal", "obstacle"] and d["dims"] == ["t", "x", "y", "z"]
    assert [r["k"] for r in d["bic"]["rows"]] == list(range(2, 9))
    assert d["training"]["n_demos"] == 12


def _edit(path: Path, fn) -> None:
    d = json.loads(path.read_text())
    fn(d)
    path.write_text(json.dumps(d))


@pytest.mark.parametrize(
    ("change", "field", "what"),
    [
        (lambda d: d.update(version=2), "version", "format version 2"),
        (lambda d: d.update(format="pickle"), "format", "takeapart.tpgmm"),
        (lambda d: d.update(dims=["t", "x", "y"]), "means", "expected"),
        (lambda d: d.update(means=np.zeros((d["components"], 3, 5)).tolist()), "means",
         "shape"),
        (lambda d: d.update(components=d["components"] + 1), "weights", "shape"),
        (lambda d: d["covariances"][0][0][1].__setitem__(1, -1.0), "covariances", "positive"),
        (lambda d: d["weights"].__setitem__(0, 5.0), "weights", "summing to 1"),
        (lambda d: d.update(robot="ur10e_9"), "robot/stage", "holds ur10e_9/pick"),
        (lambda d: d["bic"].update(chosen=1), "bic.chosen", "differs"),
        (lambda d: d.update(weights="x"), "weights", "not a regular array"),
    ],
)
def test_bad_model_files_give_clear_errors(store: ModelStore, change, field, what) -> None:
    path = store.path_for("ur10e_1", "pick")
    _edit(path, change)
    with pytest.raises(ModelFileError) as exc:
        store.get("ur10e_1", "pick")
    msg = str(exc.value)
    assert str(path) in msg and field in msg and what in msg, msg


def test_truncated_and_corrupt_files(store: ModelStore) -> None:
    path = store.path_for("ur10e_1", "pick")
    text = path.read_text()
    path.write_text(text[: len(text) // 2])
    with pytest.raises(ModelFileError, match="not valid JSON .truncated or corrupt"):
        load_model(path)
    path.write_bytes(b"\x80\x04\x95 pickle bytes")
    with pytest.raises(ModelFileError, match="UTF-8|JSON"):
        load_model(path)
    path.write_text("[1, 2]")
    with pytest.raises(ModelFileError, match="expected a JSON object"):
        load_model(path)
    with pytest.raises(ModelFileError, match=str(path.name)):
        store.list()


def test_goal_configurations_round_trip_and_are_checked(tmp_path: Path, trained, train_demos):
    """The demonstrations' final joint configurations go with the model, bit for bit, only
    where they were given; a bad list names its field."""
    from dataclasses import replace

    from takeapart.learning.train import goal_configurations

    model, table = trained
    rng = np.random.default_rng(3)
    withq = [replace(d, q=rng.uniform(-3, 3, (d.n_samples, 6))) for d in train_demos]
    gq = goal_configurations(withq)
    np.testing.assert_array_equal(gq, np.stack([d.q[-1] for d in withq]))
    assert goal_configurations(train_demos) is None  # no configurations recorded
    assert goal_configurations(withq[:3] + list(train_demos[3:])) is None  # not all
    s = ModelStore(tmp_path / "m")
    path = s.put("ur10e_1", "pick", model, table, None, gq)
    np.testing.assert_array_equal(s.get("ur10e_1", "pick").goal_q, gq)
    plain = s.put("ur10e_1", "place", model, table)
    assert "goal_configurations" not in json.loads(plain.read_text())
    assert s.get("ur10e_1", "place").goal_q is None
    for bad, what in (([], "non-empty list"), ([[0.0] * 5], r"shape \(1, 5\)"),
                      ([[0.0, 1.0, 2.0, 3.0, 4.0, "x"]], "not a regular array")):
        d = json.loads(path.read_text())
        d["goal_configurations"] = bad
        path.write_text(json.dumps(d))
        with pytest.raises(ModelFileError, match=f"goal_configurations: .*{what}"):
            load_model(path)
