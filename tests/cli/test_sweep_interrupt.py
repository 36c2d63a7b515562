"""Stopping a sweep safely (README, "Stopping and resuming a sweep"): SIGINT / SIGTERM at a
random point of a 4-trial `compare --case 1` ends with 130 / 143 within 5 s, leaves no trial
process (checked by process id), keeps whole trial files, and `--resume` gives what an
uninterrupted run of the same seeds gives. SIGKILL leaves no orphan and no temporary folder.

The default run drives the sweep with a cheap deterministic trial function
(`fake_trial.trial`, through compare's hidden --trial-function); the slow test does the same
with the real case-study-I trial."""

from __future__ import annotations

import json
import os
import random
import signal
import time
from pathlib import Path

import pytest

from .helpers import alive, start, takeapart
from .sweeps import FAKE, check_trials_folder, same_result, trial_processes, wait_until

ARGS = ["compare", "--case", "1", "--trials", "4", "--jobs", "2", "--reproducible", "--json"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("ref") / "c"
    r = takeapart(*ARGS, *FAKE, "--out", str(out), FAKE_TRIAL_S="0.2")
    assert r.rc == 0, r.err
    return json.loads(r.out)


def _interrupt(
    tmp_path: Path, signum: int, extra: list[str], trial_s: str, window: tuple[float, float],
    rng: random.Random,
) -> tuple[int, float, set[int], Path, str]:
    out = tmp_path / "c"
    (tmp_path / "tmp").mkdir(parents=True)
    p = start(*ARGS, *extra, "--out", str(out), cwd=tmp_path, FAKE_TRIAL_S=trial_s,
              TMPDIR=str(tmp_path / "tmp"))  # fmt: skip
    seen: set[int] = set()
    wait_until(lambda: (out / "sweep.json").exists(), 300, "the sweep to start")
    t_sig = time.monotonic() + rng.uniform(*window)
    while time.monotonic() < t_sig and p.poll() is None:
        seen |= trial_processes()
        time.sleep(0.05)
    assert p.poll() is None, "the sweep ended before the signal"
    seen |= trial_processes()
    p.send_signal(signum)
    t0 = time.monotonic()
    _, err = p.communicate(timeout=60)
    return p.returncode, time.monotonic() - t0, seen, out, err


@pytest.mark.parametrize("signum,status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_stops_within_5s_and_resume_matches(signum, status, reference, tmp_path):
    seed = int.from_bytes(os.urandom(4), "little")
    rng = random.Random(seed)
    rc, took, seen, out, err = _interrupt(tmp_path, signum, FAKE, "1.0", (0.0, 3.5), rng)
    why = f"random seed {seed}"
    assert rc == status, (why, err[-2000:])
    assert took <= 5.0, why
    assert seen, why  # trial processes ran, and none of them is left
    assert not {p for p in seen if alive(p)}, why
    assert "stopped after" in err and "Traceback" not in err
    kept = check_trials_folder(out)
    assert len(kept) < 8, why
    assert not list((tmp_path / "tmp").iterdir())  # no temporary folder anywhere
    r = takeapart(*ARGS, *FAKE, "--out", str(out), "--resume", FAKE_TRIAL_S="0.2")
    assert r.rc == 0, r.err
    res = json.loads(r.out)
    assert res["resumed"] == sorted(kept)
    same_result(res, reference)
    assert len(check_trials_folder(out)) == 8


def test_sigkill_leaves_no_orphan_and_resume_starts_from_finished_trials(reference, tmp_path):
    rng = random.Random(0)
    out = tmp_path / "c"
    (tmp_path / "tmp").mkdir()
    p = start(*ARGS, *FAKE, "--out", str(out), cwd=tmp_path, FAKE_TRIAL_S="1.0",
              TMPDIR=str(tmp_path / "tmp"))  # fmt: skip
    wait_until(lambda: len(list((out / "trials").glob("*.json"))) >= 2 if out.exists()
               else False, 300, "two finished trials")  # fmt: skip
    time.sleep(rng.uniform(0.1, 0.8))
    running = trial_processes()
    assert running
    p.kill()
    p.wait()
    wait_until(lambda: not {q for q in running if alive(q)}, 5, "the trials to die with it")
    kept = check_trials_folder(out, allow_tmp=True)
    assert 2 <= len(kept) < 8
    assert not list((tmp_path / "tmp").iterdir())
    r = takeapart(*ARGS, *FAKE, "--out", str(out), "--resume", FAKE_TRIAL_S="0.2")
    assert r.rc == 0, r.err
    res = json.loads(r.out)
    assert set(kept) <= set(res["resumed"])
    same_result(res, reference)
    assert len(check_trials_folder(out)) == 8  # and no temporary file left


def test_the_next_start_removes_what_a_killed_write_left(tmp_path):
    from takeapart.experiments.sweep import prepare_sweep

    (tmp_path / "trials").mkdir()
    left = [tmp_path / "trials" / ".gmm_1.json.abc123.tmp", tmp_path / ".sweep.json.x.tmp"]
    for f in left:
        f.write_text('{"half": ')
    assert prepare_sweep(tmp_path, {"sweep": "x"}, ["gmm_1"], resume=True) == {}
    assert not any(f.exists() for f in left)


def test_resume_of_another_sweep_is_a_mistake(reference, tmp_path):
    out = tmp_path / "c"
    r = takeapart(*ARGS, *FAKE, "--out", str(out), FAKE_TRIAL_S="0.05")
    assert r.rc == 0
    r = takeapart(*[a if a != "1" else "2" for a in ARGS], *FAKE, "--out", str(out), "--resume")
    assert r.rc == 2 and "holds another sweep" in r.err and "case" in r.err
    assert len(r.err.strip().splitlines()) == 1


@pytest.mark.slow
def test_real_trials_sigint_and_resume_match_an_uninterrupted_run(tmp_path):
    """The same with case study I's own trial (about 25 s a trial on two cores)."""
    r = takeapart(*ARGS, "--out", str(tmp_path / "ref"))
    assert r.rc == 0, r.err[-2000:]
    ref = json.loads(r.out)
    seed = int.from_bytes(os.urandom(4), "little")
    rng = random.Random(seed)
    rc, took, seen, out, err = _interrupt(tmp_path / "x", signal.SIGINT, [], "0", (5.0, 60.0), rng)
    assert rc == 130 and took <= 5.0, (seed, err[-2000:])
    assert seen and not {p for p in seen if alive(p)}
    kept = check_trials_folder(out)
    r = takeapart(*ARGS, "--out", str(out), "--resume")
    assert r.rc == 0, r.err[-2000:]
    res = json.loads(r.out)
    assert res["resumed"] == sorted(kept)
    same_result(res, ref)
