"""The planning problem of robot R_j: start, goal configuration and the reasons a query fails.

The paper's Algorithm 1 starts the tree at q_s, "the robot's current configuration", and the
goal tree at q_g = IK(f^(g)). An analytic UR solver returns up to eight branches (shoulder
left/right, elbow up/down, wrist flipped), each of which may be shifted by 2 pi on every
joint with +-2 pi limits. The goal rule is `takeapart.planning.goals.nearest_valid`: of the
candidates (one per branch, each at the 2 pi shift nearest q_s), those valid in the fast
scene (d_total >= d_min, within the limits), the one nearest q_s.

A goal given as a configuration is used as is (after the same validity check). Every failure
is a `ProblemError` with a short machine-readable `reason` and a sentence: `start_invalid`
(out of limits or in collision: say what touches what), `goal_unreachable` (no IK solution:
out of the arm's reach or its limits), `goal_in_collision` (every branch collides; names the
nearest contact of the best branch in the exact scene). None of these searches: a query with
an impossible goal returns at once instead of running the planner to its time limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from takeapart.planning import goals
from takeapart.planning.goals import GoalChoice
from takeapart.planning.scene import PlanningScene
from takeapart.planning.validity import FastValidity
from takeapart.world.cell import CellRobot

STAGES = ("pick", "place")


class ProblemError(Exception):
    """A query that cannot be planned; `reason` is one of the documented codes."""

    def __init__(self, reason: str, message: str):
        self.reason = reason
        self.message = message
        super().__init__(f"{reason}: {message}")


@dataclass(frozen=True, eq=False)
class PlanningProblem:
    """One query: robot, stage, start and goal configurations and TCP poses (world)."""

    robot: str
    stage: str
    q_start: np.ndarray
    q_goal: np.ndarray
    T_world_start: np.ndarray  # TCP
    T_world_goal: np.ndarray  # TCP
    d_min: float
    goal: GoalChoice | None = None

    def __post_init__(self) -> None:
        for name in ("q_start", "q_goal", "T_world_start", "T_world_goal"):
            a = np.array(getattr(self, name), dtype=np.float64, copy=True)
            a.setflags(write=False)
            object.__setattr__(self, name, a)


def _describe(exact: PlanningScene | None, q: np.ndarray) -> str:
    if exact is None:
        return ""
    d = exact.distances(q)
    if d.nearest is None:
        return ""
    return f" (nearest: {d.nearest.a} - {d.nearest.b} at {d.nearest.distance:.3f} m)"


def check_start(
    robot: CellRobot, validity: FastValidity, q_start: np.ndarray, exact: PlanningScene | None
) -> None:
    q = np.asarray(q_start, dtype=float)
    if q.shape != (6,) or not np.all(np.isfinite(q)):
        raise ProblemError("start_invalid", f"start configuration must be 6 finite values: {q}")
    if not robot.kinematics.within_limits(q, tol=1e-9):
        raise ProblemError("start_invalid", f"start configuration outside the joint limits: {q}")
    if not validity.is_valid(q):
        d = float(validity.d_total(q)[0])
        raise ProblemError(
            "start_invalid",
            f"start configuration violates d_min = {validity.d_min} m (fast scene d_total "
            f"{d:.3f} m){_describe(exact, q)}",
        )


def select_goal(
    robot: CellRobot,
    validity: FastValidity,
    T_world_goal: np.ndarray,
    q_start: np.ndarray,
    exact: PlanningScene | None = None,
) -> GoalChoice:
    """The goal configuration by the rule `goals.nearest_valid`, or a `ProblemError`."""
    b = goals.branches(robot, validity, T_world_goal, q_start)
    if len(b) == 0:
        p = np.asarray(T_world_goal)[:3, 3]
        base = robot.T_world_base[:3, 3]
        raise ProblemError(
            "goal_unreachable",
            f"no IK solution within the joint limits for the goal TCP at "
            f"{np.round(p, 3).tolist()} (world), {np.linalg.norm(p - base):.3f} m from "
            f"{robot.name}'s base",
        )
    rank = goals.nearest_valid(b)
    if rank is None:
        best = int(np.argmax(b.d_total))
        raise ProblemError(
            "goal_in_collision",
            f"all {len(b)} IK branches of the goal violate d_min = {validity.d_min} m "
            f"(best fast-scene d_total {b.d_total[best]:.3f} m){_describe(exact, b.q[best])}",
        )
    return goals.choice(b, rank, q_start)


def make_problem(
    robot: CellRobot,
    validity: FastValidity,
    q_start: np.ndarray,
    *,
    stage: str,
    T_world_goal: np.ndarray | None = None,
    q_goal: np.ndarray | None = None,
    exact: PlanningScene | None = None,
) -> PlanningProblem:
    """Build and check a query (start valid, goal reachable and valid) or raise
    `ProblemError`. Exactly one of `T_world_goal` and `q_goal` is given."""
    if stage not in STAGES:
        raise ProblemError("bad_stage", f"stage {stage!r}: expected one of {'|'.join(STAGES)}")
    if (T_world_goal is None) == (q_goal is None):
        raise ValueError("give exactly one of T_world_goal and q_goal")
    q_start = np.asarray(q_start, dtype=float)
    check_start(robot, validity, q_start, exact)
    choice = None
    if T_world_goal is not None:
        choice = select_goal(robot, validity, T_world_goal, q_start, exact)
        qg = choice.q_goal
        T_goal = np.asarray(T_world_goal, dtype=float)
    else:
        qg = np.asarray(q_goal, dtype=float)
        if qg.shape != (6,) or not robot.kinematics.within_limits(qg, tol=1e-9):
            raise ProblemError("goal_unreachable", f"goal configuration outside the limits: {qg}")
        if not validity.is_valid(qg):
            raise ProblemError(
                "goal_in_collision",
                f"goal configuration violates d_min = {validity.d_min} m "
                f"(fast scene d_total {float(validity.d_total(qg)[0]):.3f} m)"
                f"{_describe(exact, qg)}",
            )
        T_goal = robot.kinematics.fk(qg)
    return PlanningProblem(
        robot.name,
        stage,
        q_start,
        qg,
        robot.kinematics.fk(q_start),
        T_goal,
        validity.d_min,
        choice,
    )
