"""`takeapart bench`: performance figures, each with the baseline measured in the same run."""

from __future__ import annotations

import importlib
import sys
from typing import Annotated

import typer

from takeapart.errors import UserError
from takeapart.fileio import to_json

GROUPS = (
    "kinematics", "scene", "occupancy", "perception", "learning", "execution", "planning", "loop",
    "sweep",
)


def register(app: typer.Typer) -> None:
    @app.command("bench")
    def bench_cmd(
        quick: Annotated[bool, typer.Option("--quick", help="fewer repeats")] = False,
        only: Annotated[
            str | None, typer.Option("--only", help=f"one group: {', '.join(GROUPS)}")
        ] = None,
        json_out: Annotated[bool, typer.Option("--json")] = False,
    ) -> None:
        """Performance figures (medians over repeats; ratios against same-run baselines)."""
        if only is not None and only not in GROUPS:
            raise UserError(f"--only: unknown group '{only}', expected one of {', '.join(GROUPS)}")
        figures = []
        for group in GROUPS if only is None else (only,):
            print(f"bench: {group} ...", file=sys.stderr)
            mod = importlib.import_module(f"takeapart.bench.{group}")
            for f in mod.figures(quick):
                d = f.to_dict()
                d["group"] = group
                figures.append(d)
        if json_out:
            sys.stdout.write(to_json({"quick": quick, "figures": figures}) + "\n")
            return
        from rich.console import Console
        from rich.table import Table

        t = Table("figure", "value", "unit", "baseline", "baseline value", "ratio")
        for f in figures:
            bv = "" if f["baseline_value"] is None else f"{f['baseline_value']:.4g}"
            ratio = "" if f["ratio"] is None else f"{f['ratio']:.3g}"
            t.add_row(f["name"], f"{f['value']:.4g}", f["unit"], f["baseline"] or "", bv, ratio)
        Console().print(t)
