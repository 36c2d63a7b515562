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

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from takeapart.planning import goals
from takeapart.planning.goals import GoalChoice
from takeapart.planning.scene import PlanningScene
from takeapart.planning.validity import FastValidity
from takeapart.world.cell import CellRobot

STAGES = ("pick", "place")
GOAL_POLICIES = ("nearest", "sampled", "moveit", "learned")
"""How a pose goal becomes joint goals: the valid branch nearest the start (the default),
one uniformly drawn valid branch (one goal state per attempt), MoveIt's goal states
(every valid branch in a random order, added to RRTConnect's goal tree while it runs), or
the branch the model's demonstrations ended on (`planning.learned_goal`; the rule is handed
in as `branch_score`)."""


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
    q_goals: np.ndarray | None = None  # (n, 6) goal states in the planner's order (q_goal first)
    goal_policy: str = "nearest"

    def __post_init__(self) -> None:
        for name in ("q_start", "q_goal", "T_world_start", "T_world_goal", "q_goals"):
            if getattr(self, name) is None:
                continue
            a = np.array(getattr(self, name), dtype=np.float64, copy=True)
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        if self.q_goals is not None and (
            self.q_goals.ndim != 2 or self.q_goals.shape[1:] != (6,) or len(self.q_goals) == 0
        ):
            raise ValueError(f"q_goals must be (n >= 1, 6), got {self.q_goals.shape}")

    @property
    def goal_states(self) -> np.ndarray:
        """The goal configurations handed to the planner (n, 6): `q_goals`, else `q_goal`."""
        return self.q_goals if self.q_goals is not None else self.q_goal[None]


def describe_nearest(exact: PlanningScene | None, q: np.ndarray) -> str:
    """The exact scene's nearest pair at q, as a phrase for a reason (empty without one)."""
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
            f"{d:.3f} m){describe_nearest(exact, q)}",
        )


def select_goal(
    robot: CellRobot,
    validity: FastValidity,
    T_world_goal: np.ndarray,
    q_start: np.ndarray,
    exact: PlanningScene | None = None,
    policy: str = "nearest",
    rng: np.random.Generator | None = None,
    branch_score: Callable[[np.ndarray], np.ndarray] | None = None,
) -> GoalChoice:
    """The goal configuration by `policy` ("nearest": `goals.nearest_valid`; "sampled": one
    uniform valid branch, `goals.sampled_valid`; "learned": the valid branch of the highest
    `branch_score`, `goals.learned_valid`), or a `ProblemError`."""
    b = _branches(robot, validity, T_world_goal, q_start, exact)
    if policy == "sampled":
        if rng is None:
            raise ValueError("the sampled goal policy needs an rng")
        rank = goals.sampled_valid(b, rng)
    elif policy == "learned":
        if branch_score is None:
            raise ValueError("the learned goal policy needs the query's branch_score")
        rank = goals.learned_valid(b, branch_score(b.q[b.valid]))
    else:
        rank = goals.nearest_valid(b)
    if rank is None:
        _all_collide(b, validity, exact)
    return goals.choice(b, rank, q_start)


def select_goal_states(
    robot: CellRobot,
    validity: FastValidity,
    T_world_goal: np.ndarray,
    q_start: np.ndarray,
    rng: np.random.Generator,
    exact: PlanningScene | None = None,
    max_goal_samples: int = goals.MOVEIT_MAX_GOAL_SAMPLES,
) -> tuple[GoalChoice, np.ndarray]:
    """MoveIt's goal states for a pose goal (`goals.moveit_goal_states`): the choice of the
    first and all of them in order (n, 6), or a `ProblemError`."""
    b = _branches(robot, validity, T_world_goal, q_start, exact)
    idx = goals.moveit_goal_states(b, rng, max_goal_samples)
    if len(idx) == 0:
        _all_collide(b, validity, exact)
    return goals.choice(b, int(idx[0]), q_start), b.q[idx]


def _branches(robot, validity, T_world_goal, q_start, exact) -> goals.Branches:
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
    return b


def _all_collide(b: goals.Branches, validity: FastValidity, exact) -> None:
    best = int(np.argmax(b.d_total))
    raise ProblemError(
        "goal_in_collision",
        f"all {len(b)} IK branches of the goal violate d_min = {validity.d_min} m "
        f"(best fast-scene d_total {b.d_total[best]:.3f} m){describe_nearest(exact, b.q[best])}",
    )


def make_problem(
    robot: CellRobot,
    validity: FastValidity,
    q_start: np.ndarray,
    *,
    stage: str,
    T_world_goal: np.ndarray | None = None,
    q_goal: np.ndarray | None = None,
    exact: PlanningScene | None = None,
    goal_policy: str = "nearest",
    rng: np.random.Generator | None = None,
    branch_score: Callable[[np.ndarray], np.ndarray] | None = None,
) -> PlanningProblem:
    """Build and check a query (start valid, goal reachable and valid) or raise
    `ProblemError`. Exactly one of `T_world_goal` and `q_goal` is given. A pose goal becomes
    joint goals by `goal_policy` (`GOAL_POLICIES`; "moveit" and "sampled" draw from `rng`;
    "learned" ranks the valid branches by `branch_score`, `learned_goal.scorer`).
    `q_goal` (n, 6) is a set of goal states already drawn (the closed loop's MoveIt-like
    policy): the valid ones become the problem's `q_goals` (policy "states")."""
    if goal_policy not in GOAL_POLICIES:
        raise ValueError(f"goal policy {goal_policy!r}: expected one of {GOAL_POLICIES}")
    if stage not in STAGES:
        raise ProblemError("bad_stage", f"stage {stage!r}: expected one of {'|'.join(STAGES)}")
    if (T_world_goal is None) == (q_goal is None):
        raise ValueError("give exactly one of T_world_goal and q_goal")
    q_start = np.asarray(q_start, dtype=float)
    check_start(robot, validity, q_start, exact)
    choice = None
    q_goals = None
    if T_world_goal is not None:
        if goal_policy == "moveit":
            if rng is None:
                raise ValueError("the moveit goal policy needs an rng")
            choice, q_goals = select_goal_states(robot, validity, T_world_goal, q_start, rng, exact)
        else:
            choice = select_goal(robot, validity, T_world_goal, q_start, exact, goal_policy, rng,
                                 branch_score)  # fmt: skip
        qg = choice.q_goal
        T_goal = np.asarray(T_world_goal, dtype=float)
    elif np.ndim(q_goal) == 2:
        q_goals = _given_goal_states(robot, validity, np.asarray(q_goal, dtype=float), exact)
        qg = q_goals[0]
        T_goal = robot.kinematics.fk(qg)
    else:
        qg = np.asarray(q_goal, dtype=float)
        if qg.shape != (6,) or not robot.kinematics.within_limits(qg, tol=1e-9):
            raise ProblemError("goal_unreachable", f"goal configuration outside the limits: {qg}")
        if not validity.is_valid(qg):
            raise ProblemError(
                "goal_in_collision",
                f"goal configuration violates d_min = {validity.d_min} m "
                f"(fast scene d_total {float(validity.d_total(qg)[0]):.3f} m)"
                f"{describe_nearest(exact, qg)}",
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
        q_goals,
        goal_policy if T_world_goal is not None else ("given" if q_goals is None else "states"),
    )


def _given_goal_states(
    robot: CellRobot, validity: FastValidity, Q: np.ndarray, exact: PlanningScene | None
) -> np.ndarray:
    """Several given goal configurations of one pose goal (the loop's MoveIt-like goal states,
    (n, 6)): those within the limits and valid now, in the order given. MoveIt's goal sampler
    checks each goal state in the scene as it is when the request is planned, so a state that
    was valid when the motion began and is not any more (something moved next to it) is
    dropped, not planned to; `goal_in_collision` when none is left."""
    if Q.shape[1:] != (6,) or len(Q) == 0:
        raise ProblemError("goal_unreachable", f"goal states must be (n >= 1, 6), got {Q.shape}")
    ok = np.array([robot.kinematics.within_limits(q, tol=1e-9) for q in Q])
    ok &= np.asarray(validity.d_total(Q), dtype=float) >= validity.d_min
    if not ok.any():
        raise ProblemError(
            "goal_in_collision",
            f"all {len(Q)} goal states violate d_min = {validity.d_min} m or the limits"
            f"{describe_nearest(exact, Q[0])}",
        )
    return Q[ok]
