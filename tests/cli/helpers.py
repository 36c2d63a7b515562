"""Helpers of the command-line tests: the installed `takeapart` in a subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

TAKEAPART = Path(sys.executable).with_name("takeapart")
HERE = Path(__file__).parent


@dataclass
class Result:
    rc: int
    out: str
    err: str

    @property
    def err_lines(self) -> list[str]:
        return [line for line in self.err.splitlines() if line.strip()]


def cli_env(**extra: str) -> dict[str, str]:
    """The environment of a command: this one, the fake trial importable, logs in tmp."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        p for p in (str(HERE), env.get("PYTHONPATH", "")) if p
    )
    env["COLUMNS"] = "200"
    env.update(extra)
    return env


def takeapart(*args: str, cwd: Path | None = None, timeout: float = 600, **env: str) -> Result:
    p = subprocess.run(
        [str(TAKEAPART), *args], capture_output=True, text=True, cwd=cwd,
        env=cli_env(**env), timeout=timeout,
    )  # fmt: skip
    return Result(p.returncode, p.stdout, p.stderr)


def start(*args: str, cwd: Path | None = None, **env: str) -> subprocess.Popen:
    return subprocess.Popen(
        [str(TAKEAPART), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        cwd=cwd, env=cli_env(**env),
    )  # fmt: skip


def children(pid: int) -> set[int]:
    """The processes whose parent is `pid` now (from /proc)."""
    out = set()
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.add(int(d.name))
    return out


def alive(pid: int) -> bool:
    """Whether `pid` runs (a zombie waiting for PID 1 to reap it has ended)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    return "\nState:\tZ" not in status and "\nState:\tX" not in status
