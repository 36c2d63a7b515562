"""Helpers of the sweep tests: start a compare, watch its trial processes, check its folder."""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from takeapart.experiments.compare import comparable

from .helpers import HERE, alive

FAKE = ["--trial-function", "fake_trial:trial"]


def _the_tests_own(proc: Path) -> bool:
    """Whether a process runs with the tests' environment (`cli_env`: this folder on its
    PYTHONPATH, so that the fake trial imports), not that of a sweep that happens to run
    beside the tests with the same interpreter."""
    for var in (proc / "environ").read_bytes().split(b"\0"):
        if var.startswith(b"PYTHONPATH="):
            return str(HERE).encode() in var.split(b"=", 1)[1].split(os.pathsep.encode())
    return False


def trial_processes() -> set[int]:
    """Running trial processes of this checkout's interpreter (other checkouts' are not ours)
    that the tests started (`_the_tests_own`)."""
    out = set()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().split(b"\0")
            if (b"takeapart.experiments.trial" in cmd and cmd[0].decode() == sys.executable
                    and _the_tests_own(d)):  # fmt: skip
                out.add(int(d.name))
        except OSError:
            continue
    return {p for p in out if alive(p)}


def wait_until(pred, timeout: float, what: str, poll=None) -> None:
    t_end = time.monotonic() + timeout
    while not pred():
        if poll is not None:
            poll()
        if time.monotonic() > t_end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def check_trials_folder(out: Path, allow_tmp: bool = False) -> dict[str, dict]:
    """Every file in out/trials is a whole record under its own key; no temporary file (but
    where `allow_tmp`: after SIGKILL a write cut short may leave one, for the next start)."""
    tdir = out / "trials"
    tmp = set(out.rglob(".*.tmp"))
    assert allow_tmp or not tmp
    recs = {}
    for f in sorted(tdir.glob("*.json")):
        rec = json.loads(f.read_text())
        assert rec["key"] == f.stem and "error" not in rec
        assert {"planner", "trial", "seed", "case"} <= set(rec)
        recs[f.stem] = rec
    assert {p.name for p in tdir.iterdir() if p not in tmp} == {f"{k}.json" for k in recs}
    return recs


def trials_of(res: dict) -> dict[str, list[dict]]:
    return {p: [comparable(t) for t in v["trials"]] for p, v in res["planners"].items()}


def same_result(a: dict, b: dict) -> None:
    """Two comparisons of the same seeds agree trial for trial (wall-clock fields aside) and
    in every aggregate that does not measure wall time."""
    assert trials_of(a) == trials_of(b)
    for p in a["planners"]:
        for m, s in a["planners"][p]["metrics"].items():
            if "wall" not in m:
                assert s == b["planners"][p]["metrics"][m], (p, m)
