"""`takeapart --help` lists every command without importing any command module, and what it
lists is each command's own help line; a command imports its own module only."""

from __future__ import annotations

import subprocess
import sys

import pytest

from takeapart.cli import COMMANDS, load_command

PROBE = """
import sys
from takeapart.cli import run
code = run({args!r})
print("MODULES", sorted(m for m in sys.modules if m.startswith("takeapart.commands.")))
"""


def _modules(args: list[str]) -> tuple[str, list[str]]:
    p = subprocess.run([sys.executable, "-c", PROBE.format(args=args)], capture_output=True,
                       text=True, timeout=300)  # fmt: skip
    line = next(x for x in p.stdout.splitlines() if x.startswith("MODULES"))
    return p.stdout, eval(line.split(" ", 1)[1])


def test_help_lists_every_command_and_imports_none():
    out, modules = _modules(["--help"])
    assert modules == []
    for name, (_, help_line) in COMMANDS.items():
        assert name in out and help_line.split()[0] in out


@pytest.mark.parametrize("name", ["plan", "tasks", "bench"])
def test_a_command_imports_its_own_module_only(name):
    _, modules = _modules([name, "--help"])
    others = {m for m, _ in COMMANDS.values()} - {COMMANDS[name][0]}
    assert COMMANDS[name][0] in modules and not others & set(modules)


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_listed_help_is_the_commands_own(name):
    cmd = load_command(name)
    assert cmd.name == name
    assert (cmd.help or "").strip().splitlines()[0] == COMMANDS[name][1]


def test_blas_runs_on_one_thread_unless_the_user_says_otherwise():
    """`main()` defaults the BLAS thread counts before numpy is imported (it is not, by the
    command-line module itself), so a command's numpy runs as a sweep's trials do."""
    from takeapart.threads import BLAS_THREADS, single_threaded_blas

    code = "import sys, takeapart.cli; print('numpy' in sys.modules)"
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert p.stdout.split() == ["False"]
    env = {"OPENBLAS_NUM_THREADS": "4"}
    single_threaded_blas(env)
    assert env == {**BLAS_THREADS, "OPENBLAS_NUM_THREADS": "4"}


BANNER = "pybullet build time"


def test_commands_without_the_simulator_skip_the_quiet_import(monkeypatch):
    import takeapart.cli as cli

    calls = []
    monkeypatch.setattr(cli, "_quiet_pybullet", lambda: calls.append(1))
    assert cli.WITHOUT_SIMULATOR <= set(COMMANDS)
    for name in sorted(cli.WITHOUT_SIMULATOR):
        cli.load_command(name)
    assert calls == []
    cli.load_command("cell")
    assert calls == [1]


def test_commands_without_the_simulator_never_load_it(tmp_path):
    """`plan`, `tasks` and `learn` skip the quiet pybullet import (WITHOUT_SIMULATOR): were
    pybullet loaded anyway, its build-time banner would stand in their output."""
    import numpy as np

    from takeapart.learning.demos import save_npz
    from takeapart.learning.synthetic import synthetic_demos

    from .helpers import takeapart

    for args in (["plan", "--robot", "r1", "--target", "cable_1", "--json"],
                 ["tasks", "--json"]):  # fmt: skip
        r = takeapart(*args)
        assert r.rc == 0, r.err
        assert BANNER not in r.out + r.err
    demos = synthetic_demos(3, np.random.default_rng(1), robot="ur10e_1", stage="pick",
                            n_samples=30)  # fmt: skip
    f = save_npz(tmp_path / "d.npz", demos)
    r = takeapart("learn", "--demos", str(f), "--out", str(tmp_path / "store"), "--k-min", "2",
                  "--k-max", "2", "--json")  # fmt: skip
    assert r.rc == 0, r.err
    assert BANNER not in r.out + r.err
    # a command that loads it keeps the banner out of its output, as before
    r = takeapart("cell", "--out", str(tmp_path / "cell"), "--json")
    assert r.rc == 0, r.err
    assert BANNER not in r.out + r.err
