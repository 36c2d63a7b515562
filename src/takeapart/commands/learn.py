"""`takeapart learn`: train one TP-GMM per (robot, stage) found in demonstration files.

    takeapart learn --demos FILE... --out DIR [--components K] [--k-min 2 --k-max 8]
                    [--seed N] [--json]

Reads every demonstration file (.npz or .csv, see docs/demonstrations.md), groups the
demonstrations by (robot, stage), trains a TP-GMM for each group with K chosen by BIC over
[k-min, k-max] (or fixed by --components), prints the BIC table and saves each model into
the model store at DIR (`takeapart.learning.store`). With --json stdout holds one JSON
object: `models` (each `robot`, `stage`, `components`, `bic` (K -> value), `path`, plus
`n_demos`, `n_samples`, `log_likelihood`, `goal_configurations`: how many demonstrations'
final joint configurations the model keeps, 0 where the files carry none) and `out`; progress
goes to stderr.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from takeapart.errors import UserError
from takeapart.fileio import to_json
from takeapart.learning.demos import Demonstration, load_demonstrations
from takeapart.learning.store import ModelStore
from takeapart.learning.train import goal_configurations, summarise, train_tpgmm


def learn(
    demos: Annotated[
        list[Path] | None,
        typer.Option("--demos", help="Demonstration file (.npz or .csv); repeat or list."),
    ] = None,
    more: Annotated[
        list[Path] | None, typer.Argument(help="More demonstration files.", show_default=False)
    ] = None,
    out: Annotated[Path | None, typer.Option("--out", help="Model store folder.")] = None,
    components: Annotated[
        int | None, typer.Option("--components", help="Fix K instead of choosing it by BIC.")
    ] = None,
    k_min: Annotated[int, typer.Option("--k-min", help="Smallest K tried by BIC.")] = 2,
    k_max: Annotated[int, typer.Option("--k-max", help="Largest K tried by BIC.")] = 8,
    seed: Annotated[int, typer.Option("--seed", min=0, help="Random seed.")] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Train TP-GMMs (K by BIC) from demonstrations and save them into a model store."""
    files = [*(demos or []), *(more or [])]
    if not files:
        raise UserError("learn: give at least one demonstration file with --demos FILE")
    if out is None:
        raise UserError("learn: give the model store folder with --out DIR")
    if components is not None and components < 1:
        raise UserError(f"learn: --components {components}: expected a positive integer")
    if components is None and not 1 <= k_min <= k_max:
        raise UserError(f"learn: --k-min {k_min} --k-max {k_max}: expected 1 <= k-min <= k-max")
    if out.exists() and not out.is_dir():
        raise UserError(f"learn: --out {out}: exists and is not a folder")
    err = Console(stderr=True)
    groups: dict[tuple[str, str], list[Demonstration]] = {}
    sources: dict[tuple[str, str], list[str]] = {}
    for f in files:
        ds = load_demonstrations(f)
        err.print(f"read {len(ds)} demonstrations from {f}")
        for d in ds:
            groups.setdefault((d.robot, d.stage), []).append(d)
            if str(f) not in sources.setdefault((d.robot, d.stage), []):
                sources[(d.robot, d.stage)].append(str(f))
    store = ModelStore(out)
    results = []
    tables = []
    for (robot, stage), ds in sorted(groups.items()):
        err.print(f"training {robot}/{stage} on {len(ds)} demonstrations ...")
        rng = np.random.default_rng(seed)
        model, table = train_tpgmm(
            ds, range(k_min, k_max + 1), rng=rng, components=components
        )
        summary = summarise(ds, seed=seed, sources=sources[(robot, stage)])
        goal_q = goal_configurations(ds)  # None unless every demonstration carries q
        path = store.put(robot, stage, model, table, summary, goal_q)
        tables.append(table)
        results.append({
            "robot": robot,
            "stage": stage,
            "components": model.n_components,
            "goal_configurations": 0 if goal_q is None else int(len(goal_q)),
            "bic": {str(k): v for k, v in table.as_dict().items()},
            "path": str(path),
            "n_demos": summary.n_demos,
            "n_samples": summary.n_samples,
            "log_likelihood": table.row(table.chosen).log_likelihood,
        })
    if as_json:
        typer.echo(to_json({"models": results, "out": str(out)}))
        return
    _print_table(results, tables)


def _print_table(results: list[dict], tables: list) -> None:
    table = Table(title="TP-GMM training: BIC by number of components K (lower is better)")
    for col, justify in (("robot", "left"), ("stage", "left"), ("K", "right"),
                         ("BIC", "right"), ("log L", "right"), ("params", "right"),
                         ("", "left")):
        table.add_column(col, justify=justify)  # type: ignore[arg-type]
    for r, bic_table in zip(results, tables, strict=True):
        for row in bic_table.rows:
            chosen = row.k == r["components"]
            style = "bold" if chosen else None
            table.add_row(r["robot"], r["stage"], str(row.k), f"{row.bic:.1f}",
                          f"{row.log_likelihood:.1f}", str(row.n_parameters),
                          "chosen" if chosen else "", style=style)
        table.add_section()
    console = Console()
    console.print(table)
    for r in results:
        console.print(f"saved {r['robot']}/{r['stage']} (K={r['components']}, "
                      f"{r['n_demos']} demos) to {r['path']}", soft_wrap=True)


def register(app: typer.Typer) -> None:
    """Add `learn` to the `takeapart` command."""
    app.command("learn")(learn)
