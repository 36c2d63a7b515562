"""`takeapart stress`: many whole jobs (`takeapart run` trials), on the default cell with trial
seeds derived from --seed, or on random cells, each trial in a process of its own through the
sweep machinery (`takeapart.experiments.sweep`: own process groups, `DIR/trials/<key>.json`,
`--resume`, local or Ray).

Trial i has the seed `trial_seed(seed, i)` (a `SeedSequence` of (seed, i), so neighbouring
--seed values give unrelated trials). On random cells that seed is also the cell's: trial i
writes its cell with the random-cell generator (`write_cell`, the one adapter to it) into
`DIR/cells/<key>/cell.yaml`, and every trial writes its run's results there as
`results.json`. A cell that is not `ok` (every object done, no contact) is copied with its
results to `DIR/failing/<key>/` for reproduction (`takeapart run --config
DIR/failing/<key>/cell.yaml --seed <seed>`).

The report (`aggregate`): `trials`, `seed`, `cells` (each `seed`, `cell` (file), `ok`,
`completed`, `failed` (each `id`, `reason`), `contacts`, `makespan_s`, and `fault` /
`recovered`, null until the fault injection of the reliability issue fills them),
`ok_rate`, `contacts` (total) and `reasons` (reason -> count, numbers in a reason replaced by
`#` so that one cause counts once). Fault injection adds `fault` per cell and a `faults` block
beside these keys.
"""

from __future__ import annotations

import re
import shutil
import time
from collections import Counter
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from takeapart.experiments.sweep import TrialSpec, run_sweep
from takeapart.fileio import atomic_write_json

CELLS = ("default", "random")
TRIAL_FUNCTION = "takeapart.experiments.stress:run_stress_trial"
CELL_FILE = "cell.yaml"
RESULTS_FILE = "results.json"
FAILING = "failing"
CELLS_DIR = "cells"
CELL_KEYS = ("seed", "cell", "ok", "completed", "failed", "contacts", "makespan_s", "fault",
             "recovered", "fault_detail")  # fmt: skip


def trial_seed(seed: int, index: int) -> int:
    """The seed of trial `index` of a stress run with --seed `seed` (below 2**31)."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0] >> 1)


def trial_key(index: int) -> str:
    return f"cell_{index:04d}"


def default_cell_file() -> Path:
    return Path(str(resources.files("takeapart"))) / "config" / "default_cell.yaml"


def write_cell(seed: int, path: Path) -> Path:
    """Write the random cell of `seed` to `path` (`takeapart.random_cell`, the same
    draw as `takeapart cell --random SEED --write FILE`)."""
    from takeapart.random_cell import write_random_cell

    write_random_cell(seed, path)
    return path


def prepare_cell(cells: str, seed: int, workdir: Path) -> Path:
    """The trial's cell file in `workdir`: the random cell of `seed`, or a copy of the
    built-in cell (so that a failing default trial is kept like any other)."""
    workdir.mkdir(parents=True, exist_ok=True)
    path = workdir / CELL_FILE
    if cells == "random":
        return write_cell(seed, path)
    shutil.copyfile(default_cell_file(), path)
    return path


def cell_record(res: dict, seed: int, cell: Path) -> dict:
    """One cell's line of the report, from a run's results."""
    failed = [{"id": f["id"], "reason": f["reason"]} for f in res.get("failed", [])]
    contacts = int(res.get("collisions", 0))
    return {
        "seed": seed,
        "cell": str(cell),
        "ok": not failed and contacts == 0,
        "completed": list(res.get("completed", [])),
        "failed": failed,
        "contacts": contacts,
        "makespan_s": res.get("makespan_s"),
        "fault": None,
        "recovered": None,
    }


def run_stress_trial(
    cells: str, seed: int, index: int, workdir: str, planner: str = "gmm",
    goal_ik: str = "auto", count_planning_time: bool = True, fault: str | None = None,
    max_condition: float = 1e4, schedule: str = "paper", depth_noise: str = "off",
) -> dict:  # fmt: skip
    """One stress trial: its cell, the whole job on it (`run_case3`) with its fault armed
    (`experiments.faults`) and its cameras' depth noise (`sim.depth_noise.MODELS`, drawn from
    the trial's seed), its report line; the run's results.json is written beside the cell."""
    from takeapart.execution.records import GiveUp
    from takeapart.experiments.case3 import run_case3
    from takeapart.experiments.faults import install, plan_fault
    from takeapart.sim.depth_noise import make
    from takeapart.world.cell import Cell

    path = prepare_cell(cells, seed, Path(workdir))
    cell = Cell.load(path)
    models = {}
    if planner == "gmm":  # every robot's model, before anything moves
        from takeapart.planning.guidance import check_models

        models = check_models(cell)
    plan = plan_fault(fault, seed, len(cell.components)) if fault else None
    setup = (lambda loop: install(loop, plan)) if plan is not None else None
    res, _, _ = run_case3(cell, planner, seed, count_planning_time, goal_ik=goal_ik, setup=setup,
                          give_up=GiveUp(max_condition=max_condition),
                          schedule=schedule, depth_noise=make(depth_noise))  # fmt: skip
    res["models"] = models
    res["depth_noise"] = depth_noise
    line = cell_record(res, seed, path)
    if plan is not None:
        res["fault"] = plan.as_dict()
        line["fault"] = fault
        line["fault_detail"] = plan.detail if plan.injected else "not injected"
        # recovered: the fault happened, and every object was still done, with no contact
        line["recovered"] = bool(plan.injected and line["ok"])
    atomic_write_json(Path(workdir) / RESULTS_FILE, res)
    return {**line, "index": index, "wall_s": res.get("wall_s")}


def trial_specs(
    cells: str, trials: int, seed: int, out: Path, planner: str, goal_ik: str,
    count_planning_time: bool, env: dict[str, str], function: str = TRIAL_FUNCTION,
    faults: list[str] | None = None, max_condition: float = 1e4, schedule: str = "paper",
    depth_noise: str = "off",
) -> list[TrialSpec]:  # fmt: skip
    """The trials: `trials` of them, or with `faults` `trials` per fault, trial i of every
    fault on the same seed (and cell), so that the faults compare on the same jobs."""
    specs = []
    for fault in faults or [None]:
        for i in range(trials):
            s = trial_seed(seed, i)
            key = trial_key(i) if fault is None else f"{fault}_{i:04d}"
            kwargs = {"cells": cells, "seed": s, "index": i,
                      "workdir": str(out / CELLS_DIR / key), "planner": planner,
                      "goal_ik": goal_ik, "count_planning_time": count_planning_time}  # fmt: skip
            if fault is not None:
                kwargs["fault"] = fault
            if max_condition != 1e4:
                kwargs["max_condition"] = max_condition
            if schedule != "paper":  # the kwargs of earlier sweeps stay as they were (--resume)
                kwargs["schedule"] = schedule
            if depth_noise != "off":
                kwargs["depth_noise"] = depth_noise
            specs.append(TrialSpec(key, function, kwargs, {"seed": s, "index": i}, dict(env)))
    return specs


def fault_block(lines: list[dict]) -> dict:
    """Per fault: `trials`, `recovered`, `failed` (trials not recovered), `contacts`,
    `reasons` (of the objects not done), `extra_time_s` (median makespan against the
    `none` trials' median, where `none` ran), `not_injected`."""
    out: dict = {}
    by: dict[str, list[dict]] = {}
    for c in lines:
        if c.get("fault"):
            by.setdefault(c["fault"], []).append(c)
    base = [c["makespan_s"] for c in by.get("none", []) if c.get("makespan_s") is not None]
    for name, cs in by.items():
        spans = [c["makespan_s"] for c in cs if c.get("makespan_s") is not None]
        extra = (
            float(np.median(spans) - np.median(base)) if base and spans and name != "none"
            else None
        )  # fmt: skip
        reasons = Counter(reason_class(f["reason"]) for c in cs for f in c["failed"])
        out[name] = {
            "trials": len(cs),
            "recovered": sum(1 for c in cs if c.get("recovered")),
            "failed": sum(1 for c in cs if not c.get("recovered")),
            "not_injected": sum(1 for c in cs if c.get("fault_detail") == "not injected"),
            "contacts": sum(c["contacts"] for c in cs),
            "reasons": dict(sorted(reasons.items(), key=lambda kv: (-kv[1], kv[0]))),
            "extra_time_s": extra,
        }
    return out


_NUMBER = re.compile(r"[-+]?\d+(\.\d+)?(e[-+]?\d+)?")


def reason_class(reason: str) -> str:
    """A reason with its numbers replaced by '#', so that one cause counts once."""
    return _NUMBER.sub("#", reason)


def as_cell(rec: dict, out: Path) -> dict:
    """A record as a cell line: a trial that raised, or whose process died, is a cell that
    is not ok, with the error as its reason."""
    if "error" not in rec:
        return {k: rec.get(k) for k in CELL_KEYS}
    key = rec.get("key", "")
    cell = out / CELLS_DIR / key / CELL_FILE
    return {
        "seed": rec.get("seed"), "cell": str(cell) if cell.is_file() else None, "ok": False,
        "completed": [], "failed": [{"id": None, "reason": f"trial error: {rec['error']}"}],
        "contacts": 0, "makespan_s": None, "fault": None, "recovered": None,
    }  # fmt: skip


def keep_failing(rec: dict, out: Path) -> Path | None:
    """Copy a failing trial's cell and results into `out/failing/<key>/`; its folder."""
    key = rec.get("key")
    src = out / CELLS_DIR / str(key)
    if not key or not src.is_dir():
        return None
    dst = out / FAILING / str(key)
    dst.mkdir(parents=True, exist_ok=True)
    for name in (CELL_FILE, RESULTS_FILE):
        if (src / name).is_file():
            shutil.copyfile(src / name, dst / name)
    return dst


def aggregate(trials: int, seed: int, cells: str, records: list[dict], out: Path) -> dict:
    lines = [as_cell(r, out) for r in records]
    reasons = Counter(reason_class(f["reason"]) for c in lines for f in c["failed"])
    n_ok = sum(1 for c in lines if c["ok"])
    return {
        "trials": trials,
        "seed": seed,
        "cells_kind": cells,
        "cells": lines,
        "ok": n_ok,
        "ok_rate": n_ok / len(lines) if lines else 0.0,
        "contacts": sum(c["contacts"] for c in lines),
        "reasons": dict(sorted(reasons.items(), key=lambda kv: (-kv[1], kv[0]))),
        "failing": str(out / FAILING),
        "out": str(out),
        **({"faults": fault_block(lines)} if any(c.get("fault") for c in lines) else {}),
    }


def stress(
    specs: list[TrialSpec], trials: int, seed: int, cells: str, out: Path, **sweep: Any
) -> dict:
    """Run the sweep, keep the failing cells, return the report."""
    on_done = sweep.pop("on_done", None)

    def done(rec: dict) -> None:
        line = as_cell(rec, out)
        if not line["ok"]:
            keep_failing(rec, out)
        if on_done is not None:
            on_done({**rec, **line})

    t0 = time.perf_counter()
    records = run_sweep(specs, out_dir=out, on_done=done, **sweep)
    res = aggregate(trials, seed, cells, records, out)
    res["wall_s"] = time.perf_counter() - t0
    return res
