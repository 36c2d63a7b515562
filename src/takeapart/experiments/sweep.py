"""Sweeps: many independent trials, each a pure function (JSON parameters in, a JSON record
out) run in a process of its own, on this machine (`local`) or as Ray tasks (`ray`).

`compare` is a sweep (and `stress` is meant to be one): it builds a `TrialSpec` per trial and
hands them to `run_sweep`. What a sweep guarantees, whichever backend runs it:

* a trial is `python -m takeapart.experiments.trial` fed its spec on stdin; it hands its record
  back on stdout (library chatter is moved to stderr), so no scratch file exists anywhere;
  the environment is fixed (one BLAS thread, PYTHONHASHSEED=0), so the same spec gives the same
  record on either backend;
* each finished trial is written atomically to `DIR/trials/<key>.json` as soon as it finishes;
* SIGINT or SIGTERM (KeyboardInterrupt / `cli.Terminated` in the main thread) ends every trial
  process (each is the leader of its own process group, killed as a group) before the exception
  goes on, so the command leaves with 130 / 143 and no process behind;
* a trial process dies with the process that started it (PR_SET_PDEATHSIG, and a parent-pid
  watchdog where prctl is missing), so even SIGKILL of the sweep leaves no orphan;
* `resume=True` reads the finished trials back and runs only the others; a trial that was
  killed, or whose process died without a record, is run again.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from takeapart.errors import UserError
from takeapart.fileio import atomic_write_json
from takeapart.threads import BLAS_THREADS

BACKENDS = ("local", "ray")
PARENT_ENV = "TAKEAPART_TRIAL_PARENT"
# the same environment for every trial process, whichever backend starts it
TRIAL_ENV = {**BLAS_THREADS, "PYTHONHASHSEED": "0"}
MANIFEST = "sweep.json"
TRIALS = "trials"


@dataclass(frozen=True)
class TrialSpec:
    """One trial: `function` ("package.module:name") called with `kwargs`, returning a
    JSON-serialisable dict. `meta` identifies the trial in every record (also an error one);
    `env` is added to the trial process's environment."""

    key: str
    function: str
    kwargs: dict[str, Any]
    meta: dict[str, Any] = field(default_factory=dict)
    env: dict[str, str] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


# -- one trial process ---------------------------------------------------------------------------


class _Stopped(Exception):
    """The sweep is stopping: start no more trial processes."""


class _Live:
    """The trial processes running now, so that a stop can end them all."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.procs: set[subprocess.Popen] = set()
        self.stopping = False

    def start(self, cmd: list[str], env: dict[str, str]) -> subprocess.Popen:
        with self.lock:
            if self.stopping:
                raise _Stopped()
            proc = _popen(cmd, env)
            self.procs.add(proc)
            return proc

    def done(self, proc: subprocess.Popen) -> None:
        with self.lock:
            self.procs.discard(proc)

    def stop(self) -> None:
        """Start nothing more; SIGKILL every running trial's process group."""
        with self.lock:
            self.stopping = True
            for proc in self.procs:
                kill_group(proc.pid)


def _popen(cmd: list[str], env: dict[str, str]) -> subprocess.Popen:
    return subprocess.Popen(
        cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
        start_new_session=True,  # its own process group: Ctrl-C reaches the sweep only
    )  # fmt: skip


def kill_group(pid: int) -> None:
    try:
        os.killpg(pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def run_trial_process(spec: dict[str, Any], live: _Live | None = None) -> dict[str, Any]:
    """Run one trial in a fresh process and return its record (blocking). The same function
    runs a trial for the local backend (in a thread) and as a Ray task (in a Ray worker)."""
    env = {**os.environ, **TRIAL_ENV, **spec.get("env", {}), PARENT_ENV: str(os.getpid())}
    cmd = [sys.executable, "-m", "takeapart.experiments.trial"]
    proc = live.start(cmd, env) if live is not None else _popen(cmd, env)
    try:
        out, err = proc.communicate(json.dumps(spec).encode())
    finally:
        if live is not None:
            live.done(proc)
        if proc.poll() is None:  # an exception in this thread: never leave it running
            kill_group(proc.pid)
            proc.wait()
    if proc.returncode == 0 and out.strip():
        try:
            rec = json.loads(out)
            if isinstance(rec, dict):
                return rec
        except json.JSONDecodeError:
            pass
    tail = err.decode("utf-8", "replace").strip().splitlines()[-3:]
    how = (
        f"killed by signal {-proc.returncode}" if proc.returncode < 0
        else f"ended with code {proc.returncode}"
    )  # fmt: skip
    return {
        **spec.get("meta", {}), "key": spec["key"],
        "error": f"trial process {how} without a record: {' / '.join(tail)}",
        "process_error": True,
    }  # fmt: skip


# -- the sweep's folder ----------------------------------------------------------------------


def trial_path(out_dir: Path, key: str) -> Path:
    return out_dir / TRIALS / f"{key}.json"


def _read_record(path: Path, key: str) -> dict | None:
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    if not isinstance(rec, dict) or rec.get("key") != key or rec.get("process_error"):
        return None
    return rec


def prepare_sweep(
    out_dir: Path | None, manifest: dict[str, Any], keys: Iterable[str], resume: bool
) -> dict[str, dict]:
    """Before any work: the finished trials to keep (key -> record). Without `resume`, a
    folder that already holds trials is a user mistake (nothing is overwritten); with it, the
    folder's manifest must describe the same sweep (all parameters but the number of trials).
    Changes nothing on disk but removing temporary files that a killed sweep left."""
    if out_dir is None:
        if resume:
            raise UserError("--resume: give the folder of the sweep to continue with --out DIR")
        return {}
    tdir = out_dir / TRIALS
    stale = [*out_dir.glob(f".{MANIFEST}.*.tmp"), *(tdir.glob(".*.tmp") if tdir.is_dir() else [])]
    for path in stale:  # a write cut short by SIGKILL
        path.unlink(missing_ok=True)
    have = sorted(tdir.glob("*.json")) if tdir.is_dir() else []
    if not resume:
        if have:
            raise UserError(
                f"--out {out_dir}: holds {len(have)} finished trial(s) of an earlier sweep in "
                f"{tdir}; pass --resume to continue it, or choose another folder"
            )
        return {}
    mpath = out_dir / MANIFEST
    if not mpath.is_file():
        if have:
            raise UserError(f"--resume: {mpath} is missing, so {tdir} cannot be trusted")
        return {}  # nothing was finished: start from the beginning
    try:
        old = json.loads(mpath.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UserError(f"--resume: {mpath}: not a sweep manifest ({exc})") from None
    mine = {k: v for k, v in manifest.items() if k != "trials"}
    theirs = {k: v for k, v in (old if isinstance(old, dict) else {}).items() if k != "trials"}
    if mine != theirs:
        diff = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
        shown = ", ".join(f"{k}: {theirs.get(k)!r} there, {mine.get(k)!r} now" for k in diff)
        raise UserError(f"--resume: {out_dir} holds another sweep ({shown})")
    finished = {}
    for key in keys:
        rec = _read_record(trial_path(out_dir, key), key)
        if rec is not None:
            finished[key] = rec
    return finished


# -- running ---------------------------------------------------------------------------------


def run_sweep(
    specs: list[TrialSpec],
    *,
    out_dir: Path | None = None,
    manifest: dict[str, Any] | None = None,
    finished: dict[str, dict] | None = None,
    backend: str = "local",
    jobs: int = 1,
    address: str | None = None,
    on_done: Callable[[dict], None] | None = None,
) -> list[dict]:
    """Run every spec not in `finished`; return all records in the order of `specs`.
    `on_done(record)` is called in this thread as each trial finishes (with
    `record["resumed"] = True` first for each kept one)."""
    if backend not in BACKENDS:
        raise UserError(f"--backend {backend!r}: expected one of {'|'.join(BACKENDS)}")
    finished = dict(finished or {})
    if out_dir is not None:
        (out_dir / TRIALS).mkdir(parents=True, exist_ok=True)
        atomic_write_json(out_dir / MANIFEST, manifest or {})
    records: dict[str, dict] = {}
    for s in specs:
        if s.key in finished:
            records[s.key] = finished[s.key]
            if on_done is not None:
                on_done({**finished[s.key], "resumed": True})

    def finish(rec: dict) -> None:
        if out_dir is not None and not rec.get("process_error"):
            atomic_write_json(trial_path(out_dir, rec["key"]), rec)
        records[rec["key"]] = rec
        if on_done is not None:
            on_done(rec)

    todo = [s.to_dict() for s in specs if s.key not in finished]
    if todo:
        if backend == "local":
            run_local(todo, jobs, finish)
        else:
            from takeapart.experiments.sweep_ray import run_ray

            run_ray(todo, jobs, address, finish)
    return [records[s.key] for s in specs]


def run_local(todo: list[dict], jobs: int, finish: Callable[[dict], None]) -> None:
    """`jobs` trial processes at a time on this machine."""
    live = _Live()
    pool = ThreadPoolExecutor(max_workers=max(1, jobs), thread_name_prefix="trial")
    pending = {pool.submit(run_trial_process, spec, live) for spec in todo}
    try:
        while pending:
            done, pending = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            for f in done:
                finish(f.result())
    except BaseException:
        live.stop()
        for f in pending:
            f.cancel()
        deadline = time.monotonic() + 3.0
        while any(not f.done() for f in pending) and time.monotonic() < deadline:
            time.sleep(0.05)  # the threads reap their killed processes
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
