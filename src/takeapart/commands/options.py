"""Command-line options shared by `run` and `compare` (one definition, one check)."""

from __future__ import annotations

import math
import os
from typing import Annotated, Any

import typer

from takeapart.errors import UserError

Reproducible = Annotated[
    bool,
    typer.Option(
        "--reproducible",
        help="do not charge planning wall time to the simulated clock (runs and trials repeat "
        "exactly from --seed; times then exclude planning)",
    ),
]

GoalIk = Annotated[
    str,
    typer.Option(
        "--goal-ik",
        help="how a pose goal becomes joint goals: auto (moveit for the default planner, "
        "learned for gmm), moveit (every valid IK branch a goal state of one RRTConnect "
        "query, as MoveIt), nearest (the valid branch nearest the start), sampled (one "
        "random valid branch per attempt) or learned (the branch the model's demonstrations "
        "ended on) for both planners; cases 1, 2 and 3",
    ),
]

Sampler = Annotated[
    str,
    typer.Option(
        "--sampler",
        help="the GMM-informed planner's sampler: efficient (our joint-interpolation variant) "
        "or region (the paper's Algorithm 1: states, edges and shortcuts kept in the region "
        "Q); the default planner samples uniformly",
    ),
]
LOOP_SAMPLERS = ("efficient", "region")


def check_sampler(value: str) -> None:
    if value not in LOOP_SAMPLERS:
        raise UserError(f"--sampler: expected {' or '.join(LOOP_SAMPLERS)}, got '{value}'")


VaryParts = Annotated[
    bool,
    typer.Option(
        "--vary-parts/--no-vary-parts",
        help="each part of the simulated world at a pose drawn from the seed within the "
        "fixture tolerance (+-3 mm, +-2 deg of yaw; the loop learns it through its cameras)",
    ),
]


Schedule = Annotated[
    str,
    typer.Option(
        "--schedule",
        help="who works when: concurrent (every robot whenever precedence allows), paper "
        "(Table I, one task at a time) or table (the lookup table's release block)",
    ),
]

DepthNoiseOption = Annotated[
    str,
    typer.Option(
        "--depth-noise",
        help="the simulated cameras' depth: off (exact, as rendered) or d435 (a RealSense "
        "D435's noise, growing with the square of the distance, flying pixels at edges, holes "
        "on dark and grazing surfaces, 1 mm steps; drawn from the seed)",
    ),
]


def check_depth_noise(value: str) -> None:
    from takeapart.sim.depth_noise import MODELS  # the one list of models

    if value not in MODELS:
        raise UserError(f"--depth-noise: expected {' or '.join(MODELS)}, got '{value}'")


def check_schedule(value: str) -> None:
    from takeapart.loop_schedule import SCHEDULES

    if value not in SCHEDULES:
        raise UserError(f"--schedule: expected {', '.join(SCHEDULES)}, got '{value}'")


def check_goal_ik(value: str) -> None:
    from takeapart.loop import GOAL_IK

    if value not in GOAL_IK:
        raise UserError(f"--goal-ik: expected {', '.join(GOAL_IK)}, got '{value}'")


AllowFallbackModel = Annotated[
    bool,
    typer.Option(
        "--allow-fallback-model",
        help="where the model store has no TP-GMM for a (robot, stage), plan with a synthetic "
        "stand-in instead of stopping (the results then list it under fallback_models)",
    ),
]

# the rule for every --seed: a non-negative integer (numpy's SeedSequence takes any size)
SEED_MIN = 0


def seed_option(help_text: str = "random seed (an integer >= 0)") -> Any:
    return typer.Option("--seed", min=SEED_MIN, help=help_text)


def check_number(option: str, value: float, *, positive: bool = False) -> float:
    """A float option's value: finite and >= 0 (> 0 with `positive`), else a UserError."""
    if not math.isfinite(value):
        raise UserError(f"{option} {value}: expected a finite number")
    if positive and value <= 0:
        raise UserError(f"{option} {value}: expected a number > 0")
    if value < 0:
        raise UserError(f"{option} {value}: expected a number >= 0")
    return value


def allow_fallback(enabled: bool) -> None:
    """Let this process and the trial processes it starts use the synthetic stand-in model
    (`takeapart.planning.guidance.fallback_allowed`)."""
    from takeapart.planning.guidance import FALLBACK_ENV

    if enabled:
        os.environ[FALLBACK_ENV] = "1"
    else:
        os.environ.pop(FALLBACK_ENV, None)


# -- sweeps (compare, and stress later): one definition of the backend options ---------------

Backend = Annotated[
    str, typer.Option("--backend", help="where trials run: local (processes here) or ray")
]
Address = Annotated[
    str | None,
    typer.Option(
        "--address",
        help="with --backend ray: an existing cluster (auto, HOST:6379 or ray://HOST:10001); "
        "without it a local Ray runtime starts for the sweep",
    ),
]
Resume = Annotated[
    bool,
    typer.Option("--resume", help="continue the sweep in --out DIR from its finished trials"),
]


def check_sweep_options(backend: str, address: str | None, jobs: int) -> int:
    """The sweep options shared by every sweep command; returns the number of jobs."""
    from takeapart.experiments.sweep import BACKENDS

    if backend not in BACKENDS:
        raise UserError(f"--backend: expected {' or '.join(BACKENDS)}, got '{backend}'")
    if address is not None and backend != "ray":
        raise UserError("--address: only with --backend ray")
    if jobs < 0:
        raise UserError(f"--jobs: expected 0 (one per core) or more, got {jobs}")
    if backend == "ray":
        from takeapart.experiments.sweep_ray import import_ray

        import_ray()  # not installed: status 2 now, not after the set-up
        return jobs  # 0: as many at once as the cluster takes
    return jobs or (os.cpu_count() or 1)
