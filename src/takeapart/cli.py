"""The `takeapart` command (the contract in shared/DESIGN.md).

Each sub-command lives in `takeapart.commands.<name>` and registers itself on the Typer app.
`main()` always leaves through `os._exit`: OMPL 1.7.0's Python bindings crash at interpreter
exit (shared/STACK.md), which would turn every successful run into exit code 139.
"""

from __future__ import annotations

import importlib
import os
import sys

import typer

from takeapart.errors import UserError

app = typer.Typer(
    name="takeapart",
    help="Multi-robot disassembly in a simulated dual-UR10e cell.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.callback()
def _root() -> None:
    """Multi-robot disassembly in a simulated dual-UR10e cell (see shared/DESIGN.md)."""


# Sub-command modules, each with `register(app)`.
COMMAND_MODULES = (
    "takeapart.commands.run",
    "takeapart.commands.compare",
    "takeapart.commands.cell",
    "takeapart.commands.tasks",
    "takeapart.commands.learn",
    "takeapart.commands.demos",
    "takeapart.commands.plan",
    "takeapart.commands.detector",
    "takeapart.commands.bench",
)


def _register_all() -> None:
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(app)


def run(argv: list[str] | None = None) -> int:
    """Run the command line and return its exit status (no process exit)."""
    _register_all()
    try:
        app(args=argv, standalone_mode=False)
    except UserError as exc:
        print(f"takeapart: error: {exc}", file=sys.stderr)
        return 2
    except typer.Exit as exc:
        return int(exc.exit_code or 0)
    except SystemExit as exc:  # click's own usage errors
        return int(exc.code or 0) if isinstance(exc.code, int) else 1
    except Exception as exc:  # click.UsageError and friends carry their own exit code
        code = getattr(exc, "exit_code", None)
        if code is not None and hasattr(exc, "show"):
            exc.show()
            return int(code)
        raise
    return 0


def main() -> None:
    code = run(sys.argv[1:])
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
