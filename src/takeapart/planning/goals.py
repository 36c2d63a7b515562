"""Goal selection: how a pose goal (a pre-grasp, a pose above a drop-off slot) becomes a joint
goal. The one place for the rules; every caller (the planning problem, the plan command and
the planning benchmark through it, the closed loop) picks a policy here.

Candidates. An analytic UR solver gives up to eight branches (shoulder left/right, elbow
up/down, wrist flipped), each of which may be shifted by 2 pi on every joint: one candidate
per branch, at the 2 pi shift nearest the reference configuration joint by joint, within the
joint limits, nearest the reference first (`AnalyticIK.solve_sorted`; ties by branch order).

Validity, the same for every policy that checks it (`branches`): within the joint limits and
d_total >= d_min in a conservative fast scene. The check is anything with `d_total(Q)`,
`within_limits(Q)` and `d_min`: the planner's `FastValidity`, or a bare `SphereScene` with a
margin of its own (`SceneCheck`, the loop's executor scene).

Policies:

- `nearest_valid`: the valid candidate nearest the reference (the planning problem's rule,
  `takeapart.planning.problem.select_goal`: `takeapart plan`, the benchmark, the lifted
  grasp of a place query, the GMM-informed planner's goal: the branch the demonstrations
  took);
- `sampled_valid`: a uniform choice among the valid candidates, one `rng.integers(n_valid)`
  draw (MoveIt's behaviour for a pose goal: IK seeded from a random state, and RRTConnect
  connects to the first goal state it is given); `sampled_goal` falls back to the nearest
  candidate when none is valid (the planner then says why) and draws nothing then;
- `moveit_goal_states`: every valid candidate, in a random order (one `rng.permutation`),
  at most `MOVEIT_MAX_GOAL_SAMPLES` (10): the goal states MoveIt's `ConstrainedGoalSampler`
  hands OMPL for a pose goal (IK from random seeds, each valid solution a goal state, up to
  `max_goal_samples` = 10 within `max_goal_sampling_attempts` = 1000). The planner
  (`ompl_planner`, `ob.GoalStates`) adds them as goal-tree roots while RRTConnect runs; the
  first connection wins. The candidates are one per analytic branch at its 2 pi shift nearest
  the start: MoveIt's random-seed IK also returns the other 2 pi shifts of a branch (joints
  with +-2 pi limits), which only lengthen joint paths, so leaving them out favours the
  baseline, not the GMM;
  The closed loop's "moveit" policy (the default planner's goal there, `loop.default_goal_ik`)
  draws these goal states in the executor scene with `LOOP_GOAL_MARGIN_M` and the loop's
  goal rng, and hands them to every plan and replan of the motion
  (`PlanRequest.goal_states`); under the condition-number limit only those on the start's
  branch are planned to (`condition_limit.start_branch_goal_states`);
- `learned_valid`: the valid candidate on the branch (wrist, elbow, shoulder) that most of
  the model's demonstrations ended on (`learned_goal`), ties to the nearer one: the posture
  the demonstrator kept (planning problem policy "learned");
- `nearest_goal`: the nearest candidate, unchecked;
- the loop's "nearest" policy (the GMM-informed planner's goal in the closed loop): the valid
  candidate nearest the reference, as `nearest_valid`; the nearest candidate unchecked when
  none is valid (the planner then checks it and reports `goal_in_collision`). Until issue 15
  it was the nearest candidate unchecked, which failed a task whenever the nearest branch
  collides while another is free (seen on a pack turned 90 deg: the set-down's wrist turn).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from takeapart.planning.sphere_scene import SphereScene
from takeapart.world.cell import CellRobot

LOOP_GOAL_MARGIN_M = 0.02
"""The clearance the loop's sampled policy asks of a goal branch in the executor's scene."""


class GoalCheck(Protocol):
    d_min: float

    def d_total(self, Q: np.ndarray) -> np.ndarray: ...

    def within_limits(self, Q: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class SceneCheck:
    """A `GoalCheck` on a bare `SphereScene` (no certificate, no cache) with margin `d_min`."""

    scene: SphereScene
    d_min: float = LOOP_GOAL_MARGIN_M

    def d_total(self, Q: np.ndarray) -> np.ndarray:
        return self.scene.distances_batch(np.atleast_2d(np.asarray(Q, dtype=float))).d_total

    def within_limits(self, Q: np.ndarray) -> np.ndarray:
        p = self.scene.own.robot.params
        Q = np.atleast_2d(Q)
        return np.all((Q >= p.lower - 1e-9) & (Q <= p.upper + 1e-9), axis=1)


@dataclass(frozen=True, eq=False)
class Branches:
    """The candidates of a pose goal (n, 6), nearest the reference first, their fast-scene
    d_total (n,) and validity (n,)."""

    q: np.ndarray
    d_total: np.ndarray
    valid: np.ndarray

    def __len__(self) -> int:
        return len(self.q)


@dataclass(frozen=True, eq=False)
class GoalChoice:
    """The chosen goal configuration and what the rule saw."""

    q_goal: np.ndarray
    n_candidates: int  # IK branches within the limits
    n_valid: int  # of those, valid in the scene
    branch_rank: int  # rank of the chosen one by distance to q_s (0 = nearest)
    distance_rad: float  # |q_goal - q_s|


def candidates(robot: CellRobot, T_world_tcp: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    """One IK solution per branch, its 2 pi shift nearest `q_ref`, nearest first (n, 6)."""
    return robot.ik.solve_sorted(np.asarray(T_world_tcp, dtype=float), q_ref)


def branches(
    robot: CellRobot, check: GoalCheck, T_world_tcp: np.ndarray, q_ref: np.ndarray
) -> Branches:
    """The candidates and their validity by the module's one rule."""
    cand = candidates(robot, T_world_tcp, q_ref)
    if len(cand) == 0:
        return Branches(cand, np.zeros(0), np.zeros(0, dtype=bool))
    d = np.asarray(check.d_total(cand), dtype=float)
    ok = np.asarray(check.within_limits(cand), dtype=bool) & (d >= check.d_min)
    return Branches(cand, d, ok)


def nearest_valid(b: Branches) -> int | None:
    """Index of the valid candidate nearest the reference, or None."""
    idx = np.flatnonzero(b.valid)
    return int(idx[0]) if len(idx) else None


def sampled_valid(b: Branches, rng: np.random.Generator) -> int | None:
    """Index of a valid candidate drawn uniformly (one `rng.integers` draw), or None without
    drawing when none is valid."""
    idx = np.flatnonzero(b.valid)
    if len(idx) == 0:
        return None
    return int(idx[int(rng.integers(len(idx)))])


def learned_valid(b: Branches, scores: np.ndarray) -> int | None:
    """Index of the valid candidate with the highest score (`learned_goal.scorer` of the
    valid candidates, in their order), ties to the nearer one; None when none is valid."""
    idx = np.flatnonzero(b.valid)
    if len(idx) == 0:
        return None
    s = np.asarray(scores, dtype=float).reshape(-1)
    if s.shape != idx.shape:
        raise ValueError(f"learned_valid: {len(idx)} valid candidates, {len(s)} scores")
    return int(idx[int(np.argmax(s))])  # argmax: the first of equal maxima, the nearest


MOVEIT_MAX_GOAL_SAMPLES = 10
"""MoveIt's `max_goal_samples` default (ompl_interface's planning context)."""


def moveit_goal_states(
    b: Branches, rng: np.random.Generator, max_goal_samples: int = MOVEIT_MAX_GOAL_SAMPLES
) -> np.ndarray:
    """Indices of the valid candidates in a random order (one `rng.permutation` draw, none
    when nothing is valid), at most `max_goal_samples`: the goal states of a pose goal as
    MoveIt's goal sampler gives them to OMPL."""
    idx = np.flatnonzero(b.valid)
    if len(idx) == 0:
        return idx
    return idx[rng.permutation(len(idx))][: int(max_goal_samples)]


def choice(b: Branches, i: int, q_ref: np.ndarray) -> GoalChoice:
    q = b.q[i]
    return GoalChoice(
        q, len(b), int(b.valid.sum()), i, float(np.linalg.norm(q - np.asarray(q_ref, float)))
    )


def nearest_goal(robot: CellRobot, T_world_tcp: np.ndarray, q_ref: np.ndarray) -> np.ndarray | None:
    """The candidate nearest `q_ref`, unchecked (None when the pose has no IK solution)."""
    return robot.ik.solve_nearest(T_world_tcp, q_ref)


def sampled_goal(
    robot: CellRobot,
    check: GoalCheck,
    T_world_tcp: np.ndarray,
    q_ref: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray | None:
    """A valid candidate drawn uniformly; the nearest candidate when none is valid (no draw);
    None when the pose has no IK solution."""
    b = branches(robot, check, T_world_tcp, q_ref)
    i = sampled_valid(b, rng)
    if i is None:
        return b.q[0] if len(b) else None
    return b.q[i]


POLICIES = ("moveit", "nearest", "sampled", "learned")


def goal_configuration(
    policy: str,
    robot: CellRobot,
    check: GoalCheck,
    T_world_tcp: np.ndarray,
    q_ref: np.ndarray,
    rng: np.random.Generator,
    branch_score: Callable[[np.ndarray], np.ndarray] | None = None,
) -> np.ndarray | None:
    """The loop's joint goal for a pose goal by `policy`: "nearest" | "sampled" | "learned"
    (by `branch_score`, `learned_goal.scorer`) give one configuration (6,); "moveit" the goal
    states (n, 6) in their drawn order (the nearest candidate alone when none is valid: the
    planner then checks it and says why). None when the pose has no IK solution."""
    if policy == "moveit":
        b = branches(robot, check, T_world_tcp, q_ref)
        if len(b) == 0:
            return None
        idx = moveit_goal_states(b, rng)
        return b.q[idx] if len(idx) else b.q[:1]
    if policy in ("nearest", "learned"):
        b = branches(robot, check, T_world_tcp, q_ref)
        if policy == "nearest":
            i = nearest_valid(b)
        else:
            if branch_score is None:
                raise ValueError("the learned goal policy needs a branch_score")
            i = learned_valid(b, branch_score(b.q[b.valid]))
        if i is None:
            return b.q[0] if len(b) else None
        return b.q[i]
    if policy == "sampled":
        return sampled_goal(robot, check, T_world_tcp, q_ref, rng)
    raise ValueError(f"goal policy: expected one of {', '.join(POLICIES)}, got {policy!r}")
