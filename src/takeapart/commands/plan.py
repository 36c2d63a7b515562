"""`takeapart plan`: one planning query in the built-in cell (or a cell file).

    takeapart plan --robot R --target ID --stage pick|place --planner gmm|default
                   [--sampler efficient|rejection|region] [--seed N] [--time-limit S]
                   [--goal-ik nearest|sampled|moveit|learned] [--models DIR]
                   [--config FILE] [--json]

The query is the standard one of `takeapart.planning.queries`: for `pick` from the robot's
observation configuration to the pre-grasp above the target, for `place` from the lifted
grasp (part held) to the pose above the target's drop-off slot; the other robots at their
observation configurations (their arms over the table). The GMM planner uses the model of
(robot, stage) from `--models` (default: the packaged store); a missing or unusable model file
is a user mistake (status 2) unless `--allow-fallback-model` lets a missing one be replaced by
the synthetic stand-in (the JSON then says `"fallback_model": true`, and `model_source`).

With --json stdout holds one JSON object: `success`, `reason`, `planning_s`, `simplify_s`,
`path_length_m`, `joint_length_rad`, `duration_s`, `min_clearance_m` (shared/DESIGN.md) and
more (`verify_s`, `timing_s`, `in_q_raw`, `in_q_simplified`, `simplification_left_q`,
`trajectory`, `manipulability`, `q_start`, `q_goal`, `path`, `stats`, ...). The exit status
is 0 when a path was found, 1 when the query failed (the reason is in the output), 2 for a
bad argument.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from takeapart.commands.options import (
    AllowFallbackModel,
    allow_fallback,
    check_number,
    seed_option,
)
from takeapart.errors import UserError
from takeapart.fileio import to_json


def _resolve(cell, robot: str, target: str, stage: str, planner: str, sampler: str):
    from takeapart.planning.planner import PLANNERS, SAMPLER_MODES
    from takeapart.planning.problem import STAGES

    names = [r.name for r in cell.robots]
    if robot not in names:
        raise UserError(
            f"--robot {robot!r}: no such robot in the cell (robots: {', '.join(names)})"
        )
    ids = [c.id for c in cell.components]
    if target not in ids:
        known = [c.id for c in cell.all_components]
        why = "disabled in this cell" if target in known else "no such component"
        raise UserError(f"--target {target!r}: {why} (enabled: {', '.join(ids)})")
    if stage not in STAGES:
        raise UserError(f"--stage {stage!r}: expected one of {'|'.join(STAGES)}")
    if planner not in PLANNERS:
        raise UserError(f"--planner {planner!r}: expected one of {'|'.join(PLANNERS)}")
    if sampler not in SAMPLER_MODES:
        raise UserError(f"--sampler {sampler!r}: expected one of {'|'.join(SAMPLER_MODES)}")
    comp = cell.component(target)
    if stage == "place" and comp.label not in cell.dropoffs:
        raise UserError(f"--target {target!r}: no drop-off area for class '{comp.label}'")
    return comp


def plan(
    robot: Annotated[str, typer.Option("--robot", help="The planning robot (r1, r2).")],
    target: Annotated[str, typer.Option("--target", help="Component id, e.g. cable_1.")],
    stage: Annotated[str, typer.Option("--stage", help="pick or place.")] = "pick",
    planner: Annotated[str, typer.Option("--planner", help="gmm or default.")] = "gmm",
    sampler: Annotated[
        str,
        typer.Option(
            "--sampler",
            help="GMM sampler: efficient (our joint-interpolation variant), rejection, "
            "or region (Algorithm 1: samples and path kept in Q).",
        ),
    ] = "efficient",
    seed: Annotated[int, seed_option()] = 0,
    time_limit: Annotated[
        float, typer.Option("--time-limit", help="RRTConnect time limit (s).")
    ] = 5.0,
    models: Annotated[
        Path | None, typer.Option("--models", help="Model store folder (TP-GMMs).")
    ] = None,
    config: Annotated[Path | None, typer.Option("--config", help="Cell YAML.")] = None,
    fallback_model: AllowFallbackModel = False,
    goal_ik: Annotated[
        str,
        typer.Option(
            "--goal-ik",
            help="how the pose goal becomes joint goals: nearest (the valid IK branch nearest "
            "the start), sampled (one random valid branch), moveit (every valid branch a goal "
            "state, as MoveIt) or learned (the branch the model's demonstrations ended on)",
        ),
    ] = "nearest",
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Plan one pick or place motion with the default or the GMM-informed RRTConnect."""
    from takeapart.learning.store import ModelStore
    from takeapart.planning.planner import plan_motion
    from takeapart.planning.problem import GOAL_POLICIES, ProblemError
    from takeapart.planning.queries import (
        build_scenes,
        pick_goal,
        place_goal,
        start_configuration,
    )
    from takeapart.planning.validity import FastValidity
    from takeapart.world.cell import Cell

    check_number("--time-limit", time_limit, positive=True)
    if goal_ik not in GOAL_POLICIES:
        raise UserError(f"--goal-ik {goal_ik!r}: expected one of {'|'.join(GOAL_POLICIES)}")
    if models is not None and not models.is_dir():
        raise UserError(f"--models {models}: not a folder")
    cell = Cell.load(config)
    comp = _resolve(cell, robot, target, stage, planner, sampler)
    store = ModelStore(models) if models is not None else None
    fallback = False
    if planner == "gmm":  # a missing or corrupt model stops here, with status 2
        from takeapart.planning.guidance import check_models, fallbacks

        allow_fallback(fallback_model)
        fallback = bool(
            fallbacks(check_models(cell, store, [robot], (stage,), allow_fallback=fallback_model))
        )
    print(f"plan: {robot} {stage} {target} with {planner} RRTConnect ...", file=sys.stderr)
    scenes = build_scenes(cell, robot, target=comp, stage=stage)
    T_goal = pick_goal(comp) if stage == "pick" else place_goal(cell, comp)
    try:
        q_start = start_configuration(cell, robot, stage, comp, FastValidity(scenes.fast))
    except ProblemError as exc:
        out = {"success": False, "reason": f"{exc.reason}: {exc.message}", "planner": planner,
               "robot": robot, "stage": stage, "seed": seed, "target": target,
               "planning_s": 0.0, "simplify_s": 0.0, "path_length_m": None,
               "joint_length_rad": None, "duration_s": None, "min_clearance_m": None}  # fmt: skip
    else:
        res = plan_motion(
            cell, scenes, robot, q_start, stage=stage, T_goal=T_goal, planner=planner,
            sampler=sampler, seed=seed, time_limit_s=time_limit, store=store,
            goal_policy=goal_ik,
        )  # fmt: skip
        out = res.to_dict()
        out["target"] = target
    out["fallback_model"] = fallback
    if json_out:
        sys.stdout.write(to_json(out) + "\n")
    else:
        _print(out)
    if not out["success"]:
        raise typer.Exit(1)


def _fmt(v, unit: str = "", digits: int = 3) -> str:
    return "-" if v is None else f"{v:.{digits}f}{unit}"


def _print(out: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    con = Console()
    title = f"{out['robot']} {out['stage']} {out['target']}: {out['planner']} RRTConnect"
    t = Table("figure", "value", title=title)
    t.add_row("success", str(out["success"]))
    if out.get("reason"):
        t.add_row("reason", out["reason"])
    t.add_row("planning", _fmt(out["planning_s"] * 1e3, " ms", 1))
    t.add_row("simplification", _fmt(out["simplify_s"] * 1e3, " ms", 1))
    t.add_row("TCP path length", _fmt(out["path_length_m"], " m"))
    t.add_row("joint-space length", _fmt(out["joint_length_rad"], " rad"))
    t.add_row("duration", _fmt(out["duration_s"], " s"))
    t.add_row("min clearance", _fmt(out["min_clearance_m"], " m"))
    if out.get("goal_policy"):
        parts = [out["goal_policy"]]
        goal = out.get("goal")
        if goal:
            parts.append(f"IK branch {goal['chosen_rank'] + 1} of {goal['ik_branches']} by "
                         f"nearness ({goal['valid_branches']} valid)")  # fmt: skip
        demos = (out.get("stats") or {}).get("goal_demonstrations")
        if demos is not None:
            parts.append(f"{demos} demonstrations' branches")
        t.add_row("goal policy", ", ".join(parts))
    if out.get("in_q_raw") is not None:
        share = f"{out['in_q_raw']:.2f} / {out['in_q_simplified']:.2f}"
        t.add_row("TCP in Q (raw / simplified)", share)
        t.add_row("simplification left Q", str(out["simplification_left_q"]))
    if out.get("model_source"):
        t.add_row("model", out["model_source"])
    con.print(t)


def register(app: typer.Typer) -> None:
    """Add `plan` to the `takeapart` command."""
    app.command("plan")(plan)
