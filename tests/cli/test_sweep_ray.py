"""Sweeps on Ray: each trial a Ray task running the same trial process as the local backend,
on a real Ray head that the test starts on 127.0.0.1 with two workers and stops after.
Skipped only where Ray is not installed (the `[cluster]` extra)."""

from __future__ import annotations

import json
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from takeapart.experiments.compare import comparable

from .helpers import alive, cli_env, start, takeapart
from .sweeps import FAKE, check_trials_folder, same_result, trial_processes, wait_until

ray = pytest.importorskip("ray", reason="ray is not installed (pip install -e '.[cluster]')")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def head():
    """The address of a Ray head that this module starts on 127.0.0.1 with two CPUs (two
    workers), `ray start --block` in the foreground, stopped by SIGTERM after the tests."""
    tmp = Path(tempfile.mkdtemp(prefix="ray-", dir="/tmp"))  # short: Ray's socket paths
    port = _free_port()
    log = open(tmp / "head.log", "w")
    p = subprocess.Popen(
        [str(Path(sys.executable).with_name("ray")), "start", "--head", "--block",
         "--node-ip-address", "127.0.0.1", "--port", str(port), "--num-cpus", "2",
         "--include-dashboard=false", "--disable-usage-stats", "--temp-dir", str(tmp)],
        stdout=log, stderr=subprocess.STDOUT, env=cli_env(),  # its workers find fake_trial
    )  # fmt: skip
    try:
        wait_until(lambda: "will now block" in (tmp / "head.log").read_text() or
                   p.poll() is not None, 120, "the Ray head")  # fmt: skip
        assert p.poll() is None, (tmp / "head.log").read_text()[-3000:]
        yield f"127.0.0.1:{port}"
    finally:
        p.terminate()
        p.wait(timeout=60)
        log.close()
        shutil.rmtree(tmp, ignore_errors=True)


ARGS = ["compare", "--case", "1", "--trials", "2", "--jobs", "2", "--reproducible", "--json"]


def _compare(tmp_path: Path, name: str, *extra: str, trial_s: str = "0.2") -> dict:
    r = takeapart(*ARGS, *extra, "--out", str(tmp_path / name), FAKE_TRIAL_S=trial_s)
    assert r.rc == 0, r.err[-3000:]
    return json.loads(r.out)


def test_ray_equals_local_trial_for_trial(head, tmp_path):
    local = _compare(tmp_path, "local", *FAKE)
    on_ray = _compare(tmp_path, "ray", *FAKE, "--backend", "ray", "--address", head)
    assert on_ray["backend"] == "ray" and local["backend"] == "local"
    same_result(on_ray, local)
    on_disk = {k: comparable(v) for k, v in check_trials_folder(tmp_path / "ray").items()}
    assert on_disk == {k: comparable(v) for k, v in check_trials_folder(tmp_path / "local").items()}


def test_ray_sigint_stops_and_resume_matches(head, tmp_path):
    ref = _compare(tmp_path, "ref", *FAKE)
    out = tmp_path / "c"
    p = start(*ARGS, *FAKE, "--backend", "ray", "--address", head, "--out", str(out),
              FAKE_TRIAL_S="2.0")  # fmt: skip
    seen: set[int] = set()

    def poll() -> None:
        seen.update(trial_processes())

    wait_until(lambda: bool(seen) or p.poll() is not None, 120, "a trial on Ray", poll)
    time.sleep(0.5)
    poll()
    assert p.poll() is None
    p.send_signal(signal.SIGINT)
    t0 = time.monotonic()
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err[-2000:]
    assert time.monotonic() - t0 <= 5.0
    wait_until(lambda: not {q for q in seen if alive(q)}, 5, "the trial processes to end")
    kept = check_trials_folder(out)
    res = _compare(tmp_path, "c", *FAKE, "--backend", "ray", "--address", head, "--resume")
    assert res["resumed"] == sorted(kept)
    same_result(res, ref)


@pytest.mark.slow
def test_real_trials_on_ray_equal_local(head, tmp_path):
    """`compare --case 1 --trials 2 --backend ray --reproducible` equals `--backend local`,
    trial for trial, with case study I's own trial."""
    local = _compare(tmp_path, "local")
    on_ray = _compare(tmp_path, "ray", "--backend", "ray", "--address", head)
    same_result(on_ray, local)


def test_ray_without_address_starts_a_local_runtime(tmp_path):
    res = _compare(tmp_path, "own", *FAKE, "--backend", "ray", trial_s="0.05")
    assert res["backend"] == "ray" and len(res["planners"]["gmm"]["trials"]) == 2
