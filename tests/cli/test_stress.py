"""`takeapart stress` through the installed command. The default run uses the cheap stand-in
trial (`fake_trial.stress_trial`, hidden --trial-function) with the real cell handling, report,
failing-cell keeping and exit statuses; the slow test runs real whole jobs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from takeapart.experiments.stress import reason_class, trial_seed

from .helpers import takeapart

FAKE = ["--trial-function", "fake_trial:stress_trial"]


def stress(tmp: Path, *args: str, **env: str):
    return takeapart("stress", *FAKE, *args, cwd=tmp, **env)


def test_report_keys_seeds_failing_cells_and_exit_1(tmp_path: Path) -> None:
    out = tmp_path / "s"
    r = stress(tmp_path, "--trials", "6", "--jobs", "2", "--seed", "7", "--out", str(out),
               "--json")  # fmt: skip
    assert r.rc == 1, r.err  # trials 2 and 5 fail an object, trial 4 touches something
    res = json.loads(r.out)
    assert res["trials"] == 6 and res["seed"] == 7 and len(res["cells"]) == 6
    assert [c["seed"] for c in res["cells"]] == [trial_seed(7, i) for i in range(6)]
    assert len(set(c["seed"] for c in res["cells"])) == 6
    ok = [c["ok"] for c in res["cells"]]
    assert ok == [True, True, False, True, False, False]
    assert res["ok_rate"] == pytest.approx(3 / 6) and res["contacts"] == 1
    assert res["reasons"] == {"pre-grasp out of reach (# m)": 2}
    for c in res["cells"]:
        assert set(c) >= {"seed", "cell", "ok", "completed", "failed", "contacts",
                          "makespan_s", "fault", "recovered"}  # fmt: skip
        assert yaml.safe_load(Path(c["cell"]).read_text())["robots"]  # a real cell file
    failing = sorted(p.name for p in (out / "failing").iterdir())
    assert failing == ["cell_0002", "cell_0004", "cell_0005"]
    for name in failing:
        assert (out / "failing" / name / "cell.yaml").is_file()
        kept = json.loads((out / "failing" / name / "results.json").read_text())
        assert kept["failed"] or kept["collisions"]
    assert json.loads((out / "stress.json").read_text())["ok"] == 3


def test_all_ok_is_exit_0_and_the_same_seed_gives_the_same_cells(tmp_path: Path) -> None:
    a = stress(tmp_path, "--trials", "2", "--seed", "3", "--json")
    b = stress(tmp_path, "--trials", "2", "--seed", "3", "--json")
    assert a.rc == 0 and b.rc == 0, a.err
    ra, rb = json.loads(a.out), json.loads(b.out)
    assert ra["ok_rate"] == 1.0 and ra["reasons"] == {}
    strip = [{k: v for k, v in c.items() if k != "cell"} for c in ra["cells"]]
    assert strip == [{k: v for k, v in c.items() if k != "cell"} for c in rb["cells"]]
    other = json.loads(stress(tmp_path, "--trials", "2", "--seed", "4", "--json").out)
    assert [c["seed"] for c in other["cells"]] != [c["seed"] for c in ra["cells"]]


def test_resume_keeps_finished_trials(tmp_path: Path) -> None:
    out = tmp_path / "s"
    first = stress(tmp_path, "--trials", "2", "--out", str(out), "--json")
    assert first.rc == 0
    again = stress(tmp_path, "--trials", "2", "--out", str(out))
    assert again.rc == 2 and "--resume" in again.err
    r = stress(tmp_path, "--trials", "3", "--out", str(out), "--resume", "--json")
    assert r.rc == 1  # trial 2 fails an object
    assert "kept" in r.err
    assert json.loads(r.out)["cells"][:2] == json.loads(first.out)["cells"]


def test_the_schedule_reaches_every_trial(tmp_path: Path) -> None:
    runs = {}
    for schedule in ("paper", "concurrent"):
        out = tmp_path / schedule
        args = [] if schedule == "paper" else ["--schedule", schedule]
        r = stress(tmp_path, "--trials", "2", "--out", str(out), "--json", *args)
        assert r.rc == 0, r.err
        assert json.loads(r.out)["schedule"] == schedule
        runs[schedule] = [json.loads(p.read_text()) for p in sorted((out / "trials").iterdir())]
    # the paper's schedule by default; the trials' kwargs name another one only when given
    assert [t["schedule"] for t in runs["paper"]] == ["paper", "paper"]
    assert [t["schedule"] for t in runs["concurrent"]] == ["concurrent", "concurrent"]


def test_the_depth_noise_reaches_every_trial_and_the_report(tmp_path: Path) -> None:
    """`--depth-noise d435` goes to each trial and into stress.json and the manifest; without
    it neither the trials' kwargs nor the manifest change, so sweeps begun before the option
    resume (a manifest that differs refuses)."""
    out = tmp_path / "noisy"
    r = stress(tmp_path, "--trials", "2", "--out", str(out), "--json", "--depth-noise", "d435")
    assert r.rc == 0, r.err
    assert json.loads(r.out)["depth_noise"] == "d435"
    assert json.loads((out / "stress.json").read_text())["depth_noise"] == "d435"
    trials = [json.loads(p.read_text()) for p in sorted((out / "trials").iterdir())]
    assert [t["depth_noise"] for t in trials] == ["d435", "d435"]
    assert json.loads((out / "sweep.json").read_text())["depth_noise"] == "d435"
    plain = tmp_path / "plain"
    r = stress(tmp_path, "--trials", "1", "--out", str(plain), "--json")
    assert r.rc == 0 and json.loads(r.out)["depth_noise"] == "off"
    assert "depth_noise" not in json.loads((plain / "sweep.json").read_text())
    r = stress(tmp_path, "--trials", "1", "--out", str(plain), "--resume", "--depth-noise", "d435")
    assert r.rc == 2 and "another sweep (depth_noise: None there, 'd435' now)" in r.err


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--depth-noise", "kinect"], "--depth-noise: expected off or d435, got 'kinect'"),
        (["--schedule", "greedy"], "--schedule: expected"),
        (["--cells", "square"], "--cells: expected default or random, got 'square'"),
        (["--trials", "0"], "--trials: expected a positive number"),
        (["--planner", "fast"], "--planner: expected 'gmm' or 'default'"),
        (["--resume"], "--resume: give the folder"),
        (["--backend", "slurm"], "--backend: expected local or ray"),
        (["--models", "nowhere"], "--models nowhere: not a folder"),
    ],
)
def test_user_mistakes_are_status_2_in_one_line(tmp_path, args, needle) -> None:
    r = stress(tmp_path, "--trials", "1", *args)
    assert r.rc == 2, (r.rc, r.err)
    assert r.err_lines == [f"takeapart: error: {r.err_lines[0].split('error: ', 1)[1]}"]
    assert needle in r.err


def test_reason_classes_drop_numbers() -> None:
    assert reason_class("stop: predicted contact d=0.010") == "stop: predicted contact d=#"
    assert reason_class("not done after 60 s") == "not done after # s"
    assert reason_class("never detected") == "never detected"


@pytest.mark.slow
def test_real_whole_jobs_on_the_default_cell(tmp_path: Path) -> None:
    out = tmp_path / "s"
    r = takeapart("stress", "--cells", "default", "--trials", "2", "--jobs", "2", "--seed",
                  "1", "--out", str(out), "--json", cwd=tmp_path, timeout=1200)  # fmt: skip
    res = json.loads(r.out)
    assert r.rc == (0 if res["ok_rate"] == 1.0 else 1)
    for c in res["cells"]:
        results = json.loads((Path(c["cell"]).parent / "results.json").read_text())
        assert c["completed"] == results["completed"]
        assert c["contacts"] == results["collisions"]
        assert c["makespan_s"] == pytest.approx(results["makespan_s"])
        assert c["ok"] == (not results["failed"] and results["collisions"] == 0)
