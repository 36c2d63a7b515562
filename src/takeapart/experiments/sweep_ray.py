"""The Ray backend of a sweep: each trial is a Ray task that runs the same
`sweep.run_trial_process` as the local backend (a fresh trial process, its record back),
so that a cluster gives the same records as this machine.

Ray is optional (`pip install -e .[cluster]`). With no address a local Ray runtime is started
for the sweep and stopped after it; with `--address` the sweep joins an existing cluster
(`auto`, `HOST:6379` or `ray://HOST:10001`) and leaves it running. `--jobs J` keeps at most J
trials in flight (0: all at once, the cluster's CPUs decide). An interrupt cancels every
task with force (the worker ends, and its trial process with it, by PR_SET_PDEATHSIG) before
the exception goes on.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable
from typing import Any

from takeapart.errors import UserError
from takeapart.experiments.sweep import run_trial_process


def _trial_task(spec: dict[str, Any]) -> dict[str, Any]:
    return run_trial_process(spec)


def import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise UserError(
            "--backend ray: Ray is not installed; install the cluster extra "
            "(pip install -e '.[cluster]')"
        ) from None
    return ray


def start_ray(address: str | None, jobs: int) -> tuple[Any, bool]:
    """(ray, whether this call started the runtime). Keeps this process's SIGTERM handler
    (ray.init replaces it)."""
    ray = import_ray()
    if ray.is_initialized():
        return ray, False
    sigterm = signal.getsignal(signal.SIGTERM)
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                          "logging_level": "warning", "configure_logging": True}  # fmt: skip
    if address:
        kw["address"] = address
    else:
        kw["address"] = "local"
        if jobs > 0:
            kw["num_cpus"] = jobs
    try:
        ray.init(**kw)
    except (ConnectionError, ValueError, RuntimeError) as exc:
        where = address or "a local runtime"
        raise UserError(f"--backend ray: cannot start or reach Ray at {where}: {exc}") from None
    finally:
        if sigterm is not None:
            signal.signal(signal.SIGTERM, sigterm)
    return ray, True


def run_ray(
    todo: list[dict], jobs: int, address: str | None, finish: Callable[[dict], None]
) -> None:
    ray, started = start_ray(address, jobs)
    task = ray.remote(num_cpus=1, max_retries=0)(_trial_task)
    queue = list(todo)
    limit = jobs if jobs > 0 else len(queue)
    pending: list = []
    try:
        while queue or pending:
            while queue and len(pending) < limit:
                pending.append(task.remote(queue.pop(0)))
            done, pending = ray.wait(pending, num_returns=1, timeout=0.5)
            for ref in done:
                finish(ray.get(ref))
    except BaseException:
        for ref in pending:
            try:
                ray.cancel(ref, force=True)
            except Exception:
                pass
        if started:
            _shutdown(ray)
        raise
    if started:
        _shutdown(ray)


def _shutdown(ray: Any) -> None:
    try:
        ray.shutdown()
    except Exception:  # stopping a runtime we started: nothing left to save
        pass
