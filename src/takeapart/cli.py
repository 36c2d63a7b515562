"""The `takeapart` command (the contract in shared/DESIGN.md).

Each sub-command lives in `takeapart.commands.<name>` with `register(app)`. The root group
loads them lazily: `takeapart --help` lists the commands from the table below without importing
any of them (it takes about 0.2 s instead of 2 s), and `takeapart plan ...` imports only
`takeapart.commands.plan`.

Exit statuses (README.md, "Exit statuses"): 0 all that was asked was done; 1 the command ran
and its result failed; 2 a user mistake (one line `takeapart: error: ...`); 130 after SIGINT;
143 after SIGTERM; 70 an internal error (one line naming a log file that holds the traceback).
`main()` always leaves through `os._exit`: OMPL 1.7.0's Python bindings crash at interpreter
exit (shared/STACK.md), which would turn every status into 134 or 139.
"""

from __future__ import annotations

import importlib
import os
import signal
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Any

import typer
from typer.core import TyperGroup

from takeapart.errors import UserError
from takeapart.threads import single_threaded_blas

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERNAL = 70  # sysexits.h EX_SOFTWARE
EXIT_SIGINT = 128 + signal.SIGINT  # 130
EXIT_SIGTERM = 128 + signal.SIGTERM  # 143

# name -> (module with `register(app)`, one-line help shown by `takeapart --help`)
COMMANDS: dict[str, tuple[str, str]] = {
    "run": (
        "takeapart.commands.run",
        "Closed-loop disassembly of the pack: perception, tasks, planning, reactive execution.",
    ),
    "compare": (
        "takeapart.commands.compare",
        "Default against GMM-informed RRTConnect over N trials of a case study.",
    ),
    "stress": (
        "takeapart.commands.stress",
        "Many whole jobs on the built-in cell or on random cells: done, failed, contacts.",
    ),
    "cell": (
        "takeapart.commands.cell",
        "Load and check a cell; render every camera (RGB, depth, segmentation) to PNG.",
    ),
    "tasks": (
        "takeapart.commands.tasks",
        "The task plan per robot: priority, tool and travel cost of each task.",
    ),
    "learn": (
        "takeapart.commands.learn",
        "Train TP-GMMs (K by BIC) from demonstrations and save them into a model store.",
    ),
    "demos": (
        "takeapart.commands.demos",
        "Generate checked expert demonstrations (the other robot moving at random).",
    ),
    "plan": (
        "takeapart.commands.plan",
        "Plan one pick or place motion with the default or the GMM-informed RRTConnect.",
    ),
    "bench": (
        "takeapart.commands.bench",
        "Performance figures (medians over repeats; ratios against same-run baselines).",
    ),
    "detector": (
        "takeapart.commands.detector",
        "The perception model: synthetic data set, training, ONNX export, evaluation.",
    ),
}


# the command modules, for code that looks them up (no import happens through this)
COMMAND_MODULES = tuple(module for module, _ in COMMANDS.values())

# commands that never load the simulator (planning, tasks and learning import no pybullet, a
# test of tests/test_structure.py): they skip `_quiet_pybullet`, so that the simulator stays
# out of what does not use it (its import is 0.06-0.1 s alone on the machine, too little to
# show in a whole `plan`); tests/cli/test_lazy_help.py runs them and finds no banner
WITHOUT_SIMULATOR = frozenset({"plan", "tasks", "learn"})


class _Listed(typer.core.TyperCommand):
    """What `--help` shows of a command that has not been imported: its name and help line."""

    def __init__(self, name: str, help_line: str):
        super().__init__(name=name, help=help_line, short_help=help_line)


def _quiet_pybullet() -> None:
    """Import pybullet with stderr closed: its module prints a build-time banner on the C
    level, which would stand before a command's one-line error (or JSON chatter)."""
    if "pybullet" in sys.modules:
        return
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):
        return
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 2)
        os.close(null)
        try:
            import pybullet  # noqa: F401
        except ImportError:
            pass
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def load_command(name: str) -> Any:
    """The click command of `name`, built by importing its module only."""
    module, _ = COMMANDS[name]
    if name not in WITHOUT_SIMULATOR:
        _quiet_pybullet()
    sub = typer.Typer(add_completion=False, pretty_exceptions_enable=False)
    sub.callback()(lambda: None)  # a callback makes typer build a group of what registers
    importlib.import_module(module).register(sub)
    return typer.main.get_group(sub).commands[name]


class LazyGroup(TyperGroup):
    """A root group whose sub-commands are imported when one is invoked, not for `--help`."""

    def __init__(self, **attrs: Any):
        super().__init__(**attrs)
        for name, (_, help_line) in COMMANDS.items():
            self.commands.setdefault(name, _Listed(name, help_line))

    def resolve_command(self, ctx, args):  # type: ignore[no-untyped-def]
        if args and isinstance(self.commands.get(args[0]), _Listed):
            self.commands[args[0]] = load_command(args[0])
        return super().resolve_command(ctx, args)


app = typer.Typer(
    name="takeapart",
    cls=LazyGroup,
    help="Multi-robot disassembly in a simulated dual-UR10e cell.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # plain click help: rich's markdown renderer alone costs 0.1 s
)


@app.callback()
def _root() -> None:
    """Multi-robot disassembly in a simulated dual-UR10e cell (see shared/DESIGN.md)."""


class Terminated(BaseException):
    """Raised in the main thread by SIGTERM, so that `finally` blocks and sweeps clean up as
    they do for Ctrl-C (KeyboardInterrupt)."""


#: How long a signal's clean-up may take before the process leaves anyway (the contract: a
#: signalled command stops within 5 s).
SIGNAL_GRACE_S = 4.0
_leaving = threading.Event()
_watchdog: list[threading.Timer] = []
_stopping: list[tuple[int, str]] = []  # the first stop signal's (status, line)


def _flush_streams() -> None:
    """Flush stdout and stderr before `os._exit` (which skips Python's own flushing)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # a closed pipe: nothing more can reach it
            pass


def _arm_watchdog(code: int, line: str) -> None:
    """Make a signal's stop certain. The handler's exception can be lost: raised while C++
    is calling back into Python (OMPL's validity checker, state sampler or motion validator
    during a solve), it is caught by the bindings and the planner carries on, so a `run`
    would finish its job instead of stopping. The first signal therefore also starts a
    timer: if the process has not left SIGNAL_GRACE_S later, the timer prints the one line
    and leaves with the signal's status. Nothing is half written by that: results are written
    atomically and last, and trial processes die with their parent (PR_SET_PDEATHSIG)."""
    if _watchdog:
        return
    _stopping.append((code, line))
    # from now on the process is stopping: an exception that the signal's own exception sets
    # off inside a finalizer (it can land in llvmlite's `__del__` while numba compiles) would
    # print "Exception ignored ... Traceback"; the stop's one line is the whole report
    sys.unraisablehook = lambda unraisable: None

    def fire() -> None:
        if _leaving.is_set():
            return
        print(f"takeapart: {line}", file=sys.stderr)
        _flush_streams()
        os._exit(code)

    timer = threading.Timer(SIGNAL_GRACE_S, fire)
    timer.daemon = True
    _watchdog.append(timer)
    timer.start()


def _on_sigterm(signum: int, frame: Any) -> None:
    _arm_watchdog(EXIT_SIGTERM, "terminated (SIGTERM)")
    raise Terminated()


def _on_sigint(signum: int, frame: Any) -> None:
    _arm_watchdog(EXIT_SIGINT, "interrupted (SIGINT)")
    raise KeyboardInterrupt


def log_dir() -> Path:
    """Where internal errors leave their traceback: $TAKEAPART_LOG_DIR, else
    $XDG_STATE_HOME/takeapart (default ~/.local/state/takeapart)."""
    if os.environ.get("TAKEAPART_LOG_DIR"):
        return Path(os.environ["TAKEAPART_LOG_DIR"])
    state = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(state) / "takeapart"


def write_crash_log(argv: list[str], exc: BaseException) -> Path:
    """A log file holding the command line and the traceback of `exc`."""
    import tempfile

    text = (
        f"takeapart {' '.join(argv)}\n{time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())}\n\n"
        + "".join(traceback.format_exception(exc))
    )
    name = f"crash-{time.strftime('%Y%m%dT%H%M%S', time.gmtime())}-{os.getpid()}.log"
    for folder in (log_dir(), Path(tempfile.gettempdir())):
        try:
            folder.mkdir(parents=True, exist_ok=True)
            path = folder / name
            path.write_text(text, encoding="utf-8")
            return path
        except OSError:
            continue
    raise OSError("no folder to write the crash log in")


def _usage_line(exc: Any) -> str:
    ctx = getattr(exc, "ctx", None)
    where = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
    return f"takeapart: error: {exc.format_message()}{where}"


def run(argv: list[str] | None = None) -> int:
    """Run the command line and return its exit status (no process exit). Every outcome is a
    status: nothing escapes but the status itself."""
    argv = list(sys.argv[1:] if argv is None else argv)
    previous: dict[int, Any] = {}
    try:  # only the main thread can set handlers
        # SIGTERM -> Terminated; SIGINT -> KeyboardInterrupt even where the parent ignored it
        # (a shell's background job): a signal sent to takeapart always stops it, status 130
        previous[signal.SIGTERM] = signal.signal(signal.SIGTERM, _on_sigterm)
        previous[signal.SIGINT] = signal.signal(signal.SIGINT, _on_sigint)
    except ValueError:
        pass
    try:
        rv = app(args=argv, prog_name="takeapart", standalone_mode=False)
        if rv == EXIT_SIGINT:  # typer turns KeyboardInterrupt into Exit(130)
            print("takeapart: interrupted (SIGINT)", file=sys.stderr)
        return rv if isinstance(rv, int) and not isinstance(rv, bool) else EXIT_OK
    except UserError as exc:
        message = " / ".join(line for line in str(exc).splitlines() if line.strip())
        print(f"takeapart: error: {message}", file=sys.stderr)
        return EXIT_USAGE
    except typer.Exit as exc:
        return int(exc.exit_code or 0)
    except KeyboardInterrupt:
        print("takeapart: interrupted (SIGINT)", file=sys.stderr)
        return EXIT_SIGINT
    except Terminated:
        print("takeapart: terminated (SIGTERM)", file=sys.stderr)
        return EXIT_SIGTERM
    except typer.Abort:
        print("takeapart: aborted", file=sys.stderr)
        return EXIT_FAILED
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except Exception as exc:
        from typer._click.exceptions import ClickException, NoArgsIsHelpError

        if _stopping:
            # raised by what the signal's exception broke on its way (numba, interrupted
            # while it compiled a kernel, later says "no compiled object yet"): the stop's
            code, line = _stopping[0]
            print(f"takeapart: {line}", file=sys.stderr)
            return code

        if isinstance(exc, NoArgsIsHelpError):
            exc.show()
            return EXIT_USAGE
        if isinstance(exc, ClickException):  # usage errors: bad option, missing value, ...
            print(_usage_line(exc), file=sys.stderr)
            return int(exc.exit_code)
        try:
            path = write_crash_log(argv, exc)
            where = f"the traceback is in {path}"
        except OSError:
            where = "no log file could be written"
        print(
            f"takeapart: internal error: {type(exc).__name__}: {exc} ({where}; please report it)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def main() -> None:
    code = EXIT_INTERNAL
    single_threaded_blas()
    try:
        code = run(sys.argv[1:])
    except BaseException:  # a second Ctrl-C while cleaning up, or an error in the handlers
        code = EXIT_SIGINT if sys.exc_info()[0] is KeyboardInterrupt else EXIT_INTERNAL
    finally:
        _leaving.set()  # a signal's watchdog must not add its line now
        _flush_streams()
        os._exit(code)
