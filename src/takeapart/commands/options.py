"""Command-line options shared by `run` and `compare` (one definition, one check)."""

from __future__ import annotations

from typing import Annotated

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
        help="how a pose goal becomes a joint goal: auto (sampled for the default planner as "
        "MoveIt does, nearest for gmm), nearest or sampled for both",
    ),
]


def check_goal_ik(value: str) -> None:
    from takeapart.loop import GOAL_IK

    if value not in GOAL_IK:
        raise UserError(f"--goal-ik: expected {', '.join(GOAL_IK)}, got '{value}'")
