"""End to end on a reduced pack (one part per robot): `takeapart run` writes every output
of a run, and `takeapart compare` runs both planners in their own processes."""

import csv
import json
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader

from takeapart.cli import run
from takeapart.config.schema import DEFAULT_CELL

KEEP = ("leaf_cell_1", "cable_1")


@pytest.fixture(scope="module")
def reduced_cell(tmp_path_factory) -> Path:
    data = yaml.safe_load(Path(DEFAULT_CELL).read_text())
    for c in data["pack"]["components"]:
        c["enabled"] = c["id"] in KEEP
    path = tmp_path_factory.mktemp("cell") / "reduced.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="module")
def run_out(reduced_cell, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run")
    code = run(
        ["run", "--config", str(reduced_cell), "--seed", "3", "--reproducible",
         "--out", str(out), "--json"]
    )
    assert code == 0
    return out


def test_run_writes_results_report_replay_and_mcap(run_out):
    res = json.loads((run_out / "results.json").read_text())
    for key in ("planner", "seed", "completed", "failed", "objects", "makespan_s",
                "path_length_m", "swept_volume_m3", "overlap_m3", "collisions",
                "min_separation_m", "wall_s"):
        assert key in res, key
    assert sorted(res["completed"]) == sorted(KEEP) and res["failed"] == []
    assert res["collisions"] == 0
    assert set(res["swept_volume_m3"]) == {"r1", "r2"}
    # each arm sweeps far more than its own standing volume, far less than the cell
    assert all(0.05 < v < 2.0 for v in res["swept_volume_m3"].values())
    assert 0.0 <= res["overlap_m3"] <= min(res["swept_volume_m3"].values())
    objs = {o["id"]: o for o in res["objects"]}
    assert objs["leaf_cell_1"]["robot"] == "r2" and objs["cable_1"]["robot"] == "r1"
    assert res["path_length_m"] == pytest.approx(sum(o["path_length_m"] for o in objs.values()))
    with open(run_out / "objects.csv") as f:
        assert len(list(csv.DictReader(f))) == 2
    html = (run_out / "report.html").read_text()
    assert 'href="replay.html"' in html and 'href="run.mcap"' in html
    replay = (run_out / "replay.html").read_text()
    assert '<script type="application/json" id="recording">' in replay
    with open(run_out / "run.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {c.topic for c in summary.channels.values()}
    assert {"/tf", "/r1/joint_states", "/r2/joint_states", "/events", "/tasks"} <= topics


def test_a_reproducible_run_repeats_exactly(run_out, reduced_cell, tmp_path):
    again = tmp_path / "again"
    assert run(
        ["run", "--config", str(reduced_cell), "--seed", "3", "--reproducible",
         "--out", str(again), "--json"]
    ) == 0
    a = json.loads((run_out / "results.json").read_text())
    b = json.loads((again / "results.json").read_text())
    for key in ("makespan_s", "path_length_m", "swept_volume_m3", "overlap_m3", "objects"):
        assert a[key] == b[key], key


def test_run_refuses_an_out_path_that_is_a_file(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert run(["run", "--out", str(f / "sub")]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err


def test_compare_case_1_both_planners(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert run(["compare", "--case", "1", "--trials", "1", "--jobs", "2", "--seed", "4",
                "--reproducible", "--out", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["case"] == 1 and res["trials"] == 1
    for p in ("default", "gmm"):
        m = res["planners"][p]["metrics"]
        assert len(m["time_s"]["values"]) == 1 and m["collisions"]["values"] == [0]
        # both robots reach their crossing targets: deviation back to ~0 at the end
        for robot in ("r1", "r2"):
            prof = res["profiles"]["deviation"][p][robot]
            assert len(prof["mean"]) == 101 and prof["mean"][-1] < 0.02
    assert set(res["welch"]) >= {"time_s", "r1_path_length_m"}
    assert (out / "compare.json").exists() and (out / "report.html").exists()
    with open(out / "trials.csv") as f:
        assert len(list(csv.DictReader(f))) == 2


def test_compare_rejects_a_bad_case(capsys):
    assert run(["compare", "--case", "4", "--trials", "1"]) == 2
    assert "--case" in capsys.readouterr().err
