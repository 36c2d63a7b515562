"""The exit statuses of README's table, each from a subprocess of the installed command:
0 done, 1 ran but failed, 2 a user mistake (one line, no traceback, nothing written),
70 an internal error (one line naming a log file with the traceback), never a C abort.
Interrupts (130, 143) are in test_sweep_interrupt.py."""

from __future__ import annotations

import copy
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

from .helpers import start, takeapart

MODELS = Path(__file__).parents[2] / "src" / "takeapart" / "data" / "models"
CELL = Path(__file__).parents[2] / "src" / "takeapart" / "config" / "default_cell.yaml"
PLAN = ["plan", "--robot", "r1", "--target", "cable_1"]


def _cell(tmp: Path, name: str, edit, text=None) -> Path:
    d = yaml.safe_load(text or CELL.read_text())
    edit(d)
    path = tmp / name
    path.write_text(yaml.safe_dump(d))
    return path


def third_robot(d: dict) -> None:
    r3 = copy.deepcopy(d["robots"][1])
    r3.update(name="r3", base={"xyz": [0.0, 1.3, 0.0], "rpy": [0.0, 0.0, -1.5708]})
    r3.pop("camera"), r3.pop("observation", None)
    d["robots"].append(r3)


def renamed(d: dict) -> None:
    d["name"] = "another_cell"


def perception_maybe(d: dict) -> None:
    d["perception"] = {"screw_pass": "maybe"}


def perception_misspelt(d: dict) -> None:
    d["perception"] = {"screws": True}


def precedence_unknown_id(d: dict) -> None:
    d["precedence"] = [{"first": "screw_9", "then": "leaf_cell_1"}]


def precedence_against_priority(d: dict) -> None:
    d["precedence"] = [{"first": "cable_1", "then": "leaf_cell_1"}]  # Table I: cable last


def _model(tmp: Path, edit) -> Path:
    """A model store whose r1/pick model is corrupted by `edit(text or dict)`."""
    store = tmp / "models"
    store.mkdir(exist_ok=True)
    text = (MODELS / "ur10e.three_finger_gripper.pick.tpgmm.json").read_text()
    if edit == "truncate":
        new = text[: len(text) // 2]
    else:
        d = json.loads(text)
        d["robot"] = "r1"  # stored under the robot's own name, found before the shipped one
        edit(d)
        new = json.dumps(d)  # NaN written as NaN, as a careless writer would
    (store / "r1.pick.tpgmm.json").write_text(new)
    return store


def nan_mean(d):
    d["means"][0][0][1] = float("nan")


def asymmetric(d):
    d["covariances"][0][0][1][2] += 0.5


def not_pd(d):
    c = d["covariances"][0][0]
    c[1][1] = -abs(c[1][1])


def wrong_shape(d):
    d["means"] = [m[:-1] for m in d["means"]]


# (id, arguments, what the one line must name); `{tmp}` is the test's folder
USER_MISTAKES = [
    ("plan-negative-seed", [*PLAN, "--seed", "-1"], "--seed"),
    ("run-negative-seed", ["run", "--seed", "-1"], "--seed"),
    ("tasks-negative-seed", ["tasks", "--seed", "-1"], "--seed"),
    ("compare-negative-seed", ["compare", "--case", "1", "--seed", "-1"], "--seed"),
    ("demos-negative-seed", ["demos", "--seed", "-3", "--stage", "pick"], "--seed"),
    ("plan-nan-time", [*PLAN, "--time-limit", "nan"], "--time-limit"),
    ("plan-inf-time", [*PLAN, "--time-limit", "inf"], "--time-limit"),
    ("plan-negative-time", [*PLAN, "--time-limit", "-2"], "--time-limit"),
    ("plan-zero-time", [*PLAN, "--time-limit", "0"], "--time-limit"),
    ("plan-bad-goal-ik", [*PLAN, "--goal-ik", "auto"], "--goal-ik 'auto': expected one of "
     "nearest|sampled|moveit|learned"),
    ("tasks-nan-noise", ["tasks", "--noise-mm", "nan"], "--noise-mm"),
    ("tasks-negative-noise", ["tasks", "--noise-mm", "-3"], "--noise-mm"),
    ("tasks-inf-noise", ["tasks", "--noise-mm", "inf"], "--noise-mm"),
    ("not-a-number", ["tasks", "--noise-mm", "lots"], "--noise-mm"),
    ("unknown-command", ["disassemble"], "disassemble"),
    ("missing-value", ["plan", "--robot"], "--robot"),
    ("run-out-proc", ["run", "--out", "/proc/x"], "/proc/x"),
    ("compare-out-proc", ["compare", "--case", "1", "--out", "/proc/x"], "/proc/x"),
    ("run-out-sys", ["run", "--out", "/sys/x"], "/sys/x"),
    ("run-out-file", ["run", "--out", "{tmp}/a_file"], "a_file"),
    ("run-out-under-file", ["run", "--out", "{tmp}/a_file/sub"], "a_file"),
    ("cell-out-file", ["cell", "--out", "{tmp}/a_file"], "a_file"),
    ("compare-out-file", ["compare", "--case", "1", "--out", "{tmp}/a_file"], "a_file"),
    # (a third UR10e, or a robot renamed, now finds the shipped model of its tool: no
    # longer a mistake; a robot with no model at all is tested in learning/test_model_lookup)
    ("run-models-not-a-folder", ["run", "--models", "{tmp}/a_file"], "a_file"),
    ("stress-bad-cells", ["stress", "--cells", "square"], "--cells"),
    ("stress-unknown-fault", ["stress", "--faults", "none,meteor"], "meteor"),
    ("run-negative-max-condition", ["run", "--max-condition", "-1"], "--max-condition"),
    ("stress-zero-max-condition", ["stress", "--max-condition", "0"], "--max-condition"),
    ("run-negative-blocked-for", ["run", "--blocked-for", "-1"], "--blocked-for"),
    ("run-bad-schedule", ["run", "--schedule", "greedy"], "--schedule"),
    ("compare-schedule-case-1", ["compare", "--case", "1", "--schedule", "concurrent"],
     "--schedule"),
    ("run-bad-sampler", ["run", "--sampler", "fast"], "--sampler: expected efficient or region"),
    ("compare-bad-sampler", ["compare", "--case", "3", "--sampler", "fast"], "--sampler"),
    ("run-bad-goal-ik", ["run", "--goal-ik", "wild"], "--goal-ik: expected"),
    ("run-bad-depth-noise", ["run", "--depth-noise", "kinect"],
     "--depth-noise: expected off or d435, got 'kinect'"),
    ("detector-bad-depth-noise", ["detector", "eval", "--depth-noise", "on"], "--depth-noise"),
    ("eval-bad-precision", ["detector", "eval", "--precision", "fp16"],
     "--precision 'fp16': expected one of float32, int8"),
    ("eval-model-and-precision", ["detector", "eval", "--precision", "int8", "--model",
                                  "{tmp}/m.onnx"], "not both"),  # fmt: skip
    ("quantize-no-out", ["detector", "quantize"], "--out"),
    ("quantize-out-not-onnx", ["detector", "quantize", "--out", "{tmp}/m.txt"], "m.txt"),
    ("quantize-out-no-folder", ["detector", "quantize", "--out", "{tmp}/none/m.onnx"],
     "no folder"),
    ("quantize-zero-calib", ["detector", "quantize", "--out", "{tmp}/m.onnx", "--calib-count",
                             "0"], "--calib-count 0"),  # fmt: skip
    ("quantize-no-model", ["detector", "quantize", "--out", "{tmp}/m.onnx", "--model",
                           "{tmp}/none.onnx"], "none.onnx: no such file"),  # fmt: skip
    ("plan-no-model", [*PLAN, "--models", "{empty}"], "--allow-fallback-model"),
    ("plan-model-truncated", [*PLAN, "--models", "{truncate}"], "not valid JSON"),
    ("plan-model-nan", [*PLAN, "--models", "{nan}"], "means: contains NaN"),
    ("plan-model-asymmetric", [*PLAN, "--models", "{asym}"], "covariances: not symmetric"),
    ("plan-model-not-pd", [*PLAN, "--models", "{notpd}"], "not all positive definite"),
    ("plan-model-wrong-shape", [*PLAN, "--models", "{shape}"], "means: shape"),
    ("compare-bad-backend", ["compare", "--case", "1", "--backend", "slurm"], "--backend"),
    ("compare-address-local", ["compare", "--case", "1", "--address", "auto"], "--address"),
    ("compare-resume-no-out", ["compare", "--case", "1", "--resume"], "--resume"),
    ("compare-bad-case", ["compare", "--case", "4"], "--case"),
    ("compare-zero-trials", ["compare", "--trials", "0"], "--trials"),
    ("run-perception-not-bool", ["run", "--config", "{maybe}"],
     "maybe.yaml: field 'perception.screw_pass': Input should be a valid boolean"),
    ("run-perception-misspelt", ["run", "--config", "{misspelt}"],
     "field 'perception.screws': unknown field"),
    ("run-precedence-unknown-id", ["run", "--config", "{unknown_id}"],
     "unknown_id.yaml: field 'precedence[0].first': no component 'screw_9'"),
    ("run-precedence-never-released", ["run", "--schedule", "paper", "--config", "{against}",
                                       "--out", "{tmp}/run"],
     "against.yaml: field 'precedence[0]': cable_1 before leaf_cell_1 can never be released"),
    ("cell-precedence-unknown-id", ["cell", "--config", "{unknown_id}"],
     "field 'precedence[0].first'"),
    ("compare-precedence-never-released", ["compare", "--case", "3", "--config", "{against}",
                                           "--trials", "1", "--out", "{tmp}/c3"],
     "against.yaml: field 'precedence[0]': cable_1 before leaf_cell_1 can never be released"),
]


@pytest.fixture
def places(tmp_path: Path) -> dict[str, str]:
    (tmp_path / "a_file").write_text("not a folder\n")
    (tmp_path / "empty").mkdir()
    p = {"tmp": str(tmp_path), "empty": str(tmp_path / "empty"),
         "three": str(_cell(tmp_path, "three.yaml", third_robot)),
         "maybe": str(_cell(tmp_path, "maybe.yaml", perception_maybe)),
         "misspelt": str(_cell(tmp_path, "misspelt.yaml", perception_misspelt)),
         "unknown_id": str(_cell(tmp_path, "unknown_id.yaml", precedence_unknown_id)),
         "against": str(_cell(tmp_path, "against.yaml", precedence_against_priority)),
         "renamed": str(_cell(tmp_path, "renamed.yaml", renamed,
                              CELL.read_text().replace("r1", "left")))}  # fmt: skip
    for key, edit in (("truncate", "truncate"), ("nan", nan_mean), ("asym", asymmetric),
                      ("notpd", not_pd), ("shape", wrong_shape)):  # fmt: skip
        sub = tmp_path / key
        sub.mkdir()
        p[key] = str(_model(sub, edit))
    return p


def _listing(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.mark.parametrize(
    "args,names", [pytest.param(a, n, id=i) for i, a, n in USER_MISTAKES]
)
def test_user_mistake_is_one_line_status_2_nothing_written(args, names, places, tmp_path):
    before = _listing(tmp_path)
    r = takeapart(*(a.format(**places) for a in args), cwd=tmp_path)
    assert r.rc == 2, (r.rc, r.err[-2000:])
    assert len(r.err_lines) == 1, r.err
    assert r.err_lines[0].startswith("takeapart: error: ")
    assert names in r.err_lines[0]
    assert "Traceback" not in r.err and r.out == ""
    assert _listing(tmp_path) == before  # nothing written, not even an empty folder


def test_model_error_names_the_file(places, tmp_path):
    r = takeapart(*PLAN, "--models", places["asym"], cwd=tmp_path)
    assert r.rc == 2 and str(Path(places["asym"]) / "r1.pick.tpgmm.json") in r.err


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder")
def test_read_only_out_folder(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        r = takeapart("run", "--out", str(ro / "run"), cwd=tmp_path)
    finally:
        ro.chmod(0o755)
    assert r.rc == 2 and "not writable" in r.err and not (ro / "run").exists()


def test_existing_trials_without_resume_is_a_mistake(tmp_path):
    (tmp_path / "sweep" / "trials").mkdir(parents=True)
    (tmp_path / "sweep" / "trials" / "default_0.json").write_text("{}")
    r = takeapart("compare", "--case", "1", "--out", str(tmp_path / "sweep"))
    assert r.rc == 2 and "--resume" in r.err and len(r.err_lines) == 1


def test_fallback_model_only_when_asked_and_results_say_so(places, tmp_path):
    r = takeapart(*PLAN, "--models", places["empty"], "--json", cwd=tmp_path)
    assert r.rc == 2
    r = takeapart(*PLAN, "--models", places["empty"], "--allow-fallback-model", "--json")
    assert r.rc == 0, r.err
    d = json.loads(r.out)
    assert d["success"] and d["fallback_model"] is True
    assert d["model_source"].startswith("synthetic-corridor")
    r = takeapart(*PLAN, "--json")  # the packaged store has the model: no fallback
    d = json.loads(r.out)
    assert r.rc == 0 and d["fallback_model"] is False
    assert d["model_source"].endswith("ur10e.three_finger_gripper.pick.tpgmm.json")


def test_plan_with_the_learned_goal_branch():
    """`plan --goal-ik learned` plans to the branch of the shipped model's 40 demonstrations."""
    r = takeapart(*PLAN, "--goal-ik", "learned", "--json")
    d = json.loads(r.out)
    assert r.rc == 0 and d["success"] and d["goal_policy"] == "learned"
    assert d["stats"]["goal_demonstrations"] == 40


def test_plan_found_0_and_plan_failed_1():
    r = takeapart(*PLAN, "--planner", "default", "--json")
    assert r.rc == 0 and json.loads(r.out)["success"] is True
    r = takeapart(*PLAN, "--time-limit", "0.0001", "--planner", "default", "--json")
    assert r.rc == 1, r.err
    d = json.loads(r.out)
    assert d["success"] is False and d["reason"]


def test_done_is_0():
    assert takeapart("--help").rc == 0
    r = takeapart("tasks", "--json")
    assert r.rc == 0 and json.loads(r.out)["plan"]


def test_compare_with_a_failed_trial_is_1(tmp_path):
    r = takeapart(
        "compare", "--case", "1", "--trials", "2", "--jobs", "2", "--out", str(tmp_path / "c"),
        "--trial-function", "fake_trial:failing_trial", "--json", FAKE_TRIAL_S="0.1",
    )  # fmt: skip
    assert r.rc == 1, r.err
    d = json.loads(r.out)
    errors = [t for p in d["planners"].values() for t in p["trials"] if "error" in t]
    assert [(t["planner"], t["trial"]) for t in errors] == [("gmm", 1)]
    assert "RuntimeError: this trial fails" in errors[0]["error"]
    assert (tmp_path / "c" / "compare.json").is_file()


def test_internal_error_names_a_log_with_the_traceback(tmp_path):
    """A bug (here injected through sitecustomize, after OMPL was imported, so that leaving
    through the interpreter would abort in C) gives one line naming the log, status 70."""
    inject = tmp_path / "inject"
    inject.mkdir()
    (inject / "sitecustomize.py").write_text(
        "import ompl.base  # its exit-time crash is what os._exit avoids\n"
        "import takeapart.tasks.planner as p\n"
        "def broken(*a, **k):\n    raise RuntimeError('a bug in the task planner')\n"
        "p.plan_tasks = broken\n"
    )
    logs = tmp_path / "logs"
    r = takeapart("tasks", PYTHONPATH=str(inject), TAKEAPART_LOG_DIR=str(logs))
    assert r.rc == 70, (r.rc, r.err)
    line = r.err_lines[-1]
    assert line.startswith("takeapart: internal error: RuntimeError: a bug in the task planner")
    assert "Traceback" not in r.err
    (log,) = logs.glob("crash-*.log")
    assert str(log) in line
    text = log.read_text()
    assert "Traceback" in text and "RuntimeError: a bug in the task planner" in text


def unreachable_dropoff(d: dict) -> None:
    """Only the cable to take out, and its drop-off area 2.6 m away, out of both arms' reach."""
    for c in d["pack"]["components"]:
        c["enabled"] = c["id"] == "cable_1"
    for area in d["dropoffs"]:
        if area["label"] == "cable":
            area["center"] = [-0.5, 2.6, 0.0]


@pytest.mark.slow
def test_run_with_a_failed_object_is_1(tmp_path):
    """The run ran and its result failed (an object not taken out): status 1, and its
    results are written all the same."""
    cell = _cell(tmp_path, "unreachable.yaml", unreachable_dropoff)
    r = takeapart("run", "--config", str(cell), "--out", str(tmp_path / "o"), "--json")
    assert r.rc == 1, r.err[-2000:]
    res = json.loads(r.out)
    assert "cable_1" in {f["id"] for f in res["failed"]}
    assert json.loads((tmp_path / "o" / "results.json").read_text())["failed"] == res["failed"]


@pytest.mark.slow
def test_run_completed_is_0(tmp_path):
    """Every object completed with no contact: status 0 (the default job)."""
    r = takeapart("run", "--reproducible", "--json")
    res = json.loads(r.out)
    assert r.rc == (1 if res["failed"] or res["collisions"] else 0)
    assert r.rc == 0, (res["failed"], res["collisions"])


def _read_stderr(p) -> tuple[list[str], threading.Thread]:
    """The list that `p`'s stderr lines are read into as they come, and its reader thread."""
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(p.stderr), daemon=True)
    reader.start()
    return lines, reader


def _signal_and_wait(p, reader, lines: list[str], signum, timeout: float) -> tuple[float, str]:
    """Send `signum`, wait for the exit: (seconds it took, all of stderr)."""
    p.send_signal(signum)
    t0 = time.monotonic()
    p.wait(timeout=timeout)
    took = time.monotonic() - t0
    reader.join(timeout=10)
    return took, "".join(lines)


@pytest.mark.parametrize("signum,status,word", [(signal.SIGINT, 130, "interrupted"),
                                                (signal.SIGTERM, 143, "terminated")])
def test_signal_during_a_run(signum, status, word, tmp_path):
    """Ctrl-C or SIGTERM in the middle of the main job: its status, one line, no traceback,
    no half-written results, within 5 s."""
    p = start("run", "--out", str(tmp_path / "o"), cwd=tmp_path)
    lines, reader = _read_stderr(p)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and p.poll() is None:
        if any(line.startswith("takeapart run: ") for line in lines):
            break  # the checks passed and the loop runs
        time.sleep(0.1)
    time.sleep(2.0)
    assert p.poll() is None
    took, err = _signal_and_wait(p, reader, lines, signum, timeout=60)
    assert p.returncode == status, err[-2000:]
    assert took <= 5.0
    assert "Traceback" not in err and f"takeapart: {word}" in err
    assert not (tmp_path / "o").exists()  # nothing half written


STUBBORN = """\
import sys, time
import ompl.base  # its exit-time crash is what os._exit avoids
import takeapart.tasks.planner as p
def stubborn(*a, **k):
    print("test: in the stubborn part", file=sys.stderr, flush=True)
    end = time.monotonic() + 60
    while time.monotonic() < end:
        try:
            time.sleep(0.01)
        except BaseException:
            pass  # what C++ bindings do with an exception raised in a Python callback
    raise RuntimeError("the signal did not stop the command")
p.plan_tasks = stubborn
"""


@pytest.mark.parametrize("signum,status,word", [(signal.SIGINT, 130, "interrupted"),
                                                (signal.SIGTERM, 143, "terminated")])
def test_a_signal_whose_exception_is_swallowed_still_stops(signum, status, word, tmp_path):
    """A signal's exception raised while C++ calls back into Python (OMPL's validity checker
    during a solve) is caught by the bindings. Injected here as code that swallows every
    exception: the command still stops within 5 s with the signal's status and one line."""
    inject = tmp_path / "inject"
    inject.mkdir()
    (inject / "sitecustomize.py").write_text(STUBBORN)
    p = start("tasks", cwd=tmp_path, PYTHONPATH=str(inject))
    lines, reader = _read_stderr(p)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not any("stubborn" in line for line in lines):
        assert p.poll() is None, "".join(lines)
        time.sleep(0.05)
    took, err = _signal_and_wait(p, reader, lines, signum, timeout=30)
    assert p.returncode == status, err[-2000:]
    assert took <= 5.0
    assert "Traceback" not in err
    assert [line for line in err.splitlines() if line.startswith("takeapart:")] == [
        f"takeapart: {word} ({'SIGINT' if status == 130 else 'SIGTERM'})"
    ]


def test_a_third_ur10e_plans_with_the_shipped_model_of_its_tool(places, tmp_path):
    """The any-cell lookup through the command: r3 (a UR10e with the vacuum gripper, a name
    no model has) plans with `ur10e.vacuum_gripper.pick`, not a fallback."""
    r = takeapart("plan", "--config", places["three"], "--robot", "r3", "--target",
                  "leaf_cell_2", "--json", cwd=tmp_path)  # fmt: skip
    assert r.rc == 0, r.err
    d = json.loads(r.out)
    assert d["fallback_model"] is False
    assert d["model_source"].endswith("ur10e.vacuum_gripper.pick.tpgmm.json")


def test_once_a_signal_stops_the_process_a_finalizer_error_prints_no_traceback():
    """The signal's exception can land inside a finalizer (llvmlite's `__del__` while numba
    compiles, seen once in CI under load): Python then reports "Exception ignored ... Traceback"
    on stderr. After a stop signal that report is silenced; before it, it is not."""
    code = (
        "import gc, os, sys\n"
        "import takeapart.cli as cli\n"
        "class Bad:\n"
        "    def __del__(self):\n"
        "        raise AttributeError('finalizer error')\n"
        "Bad(); gc.collect()\n"  # before a signal: reported as usual
        "print('--- stopping', file=sys.stderr, flush=True)\n"
        "cli._arm_watchdog(143, 'terminated (SIGTERM)')\n"
        "Bad(); gc.collect()\n"
        "sys.stderr.flush(); os._exit(0)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    before, _, after = out.stderr.partition("--- stopping")
    assert "Traceback" in before and "finalizer error" in before
    assert "Traceback" not in after and "finalizer error" not in after


def test_an_error_that_the_stop_signal_sets_off_ends_with_the_signals_status():
    """Seen once in CI: SIGINT landed while numba compiled a kernel, and the next call of that
    kernel raised RuntimeError ("no compiled object yet"), an internal error, status 70,
    instead of 130. After a stop signal, an error is the stop's consequence: its status and
    its one line; before a signal, an error stays an internal error."""
    code = (
        "import sys\n"
        "import takeapart.cli as cli\n"
        "stop = '--stop' in sys.argv\n"
        "@cli.app.command('boom')\n"
        "def boom() -> None:\n"
        "    if stop:\n"
        "        cli._arm_watchdog(130, 'interrupted (SIGINT)')\n"
        "    raise RuntimeError('no compiled object yet')\n"
        "sys.exit(cli.run(['boom']))\n"
    )
    env = {**os.environ, "TAKEAPART_LOG_DIR": "/tmp"}
    stopped = subprocess.run([sys.executable, "-c", code, "--stop"], capture_output=True,
                             text=True, timeout=60, env=env)  # fmt: skip
    assert stopped.returncode == 130, stopped.stderr
    assert stopped.stderr.strip().splitlines()[-1] == "takeapart: interrupted (SIGINT)"
    assert "internal error" not in stopped.stderr
    plain = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           timeout=60, env=env)  # fmt: skip
    assert plain.returncode == 70, plain.stderr
    assert "internal error: RuntimeError: no compiled object yet" in plain.stderr
