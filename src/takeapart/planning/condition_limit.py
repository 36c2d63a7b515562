"""A condition-number limit in the validity of plans: every state of a path keeps
lambda_max / lambda_min of J J^T under `max_condition` (the measure the case studies report
as `condition_peak`, `takeapart.robots.singularity`), so that planned motions keep away from
the wrist, elbow and shoulder singularities where the paper's robot lost dexterity (its
"Failure modes"; case study II's paths peaked at 1e8-1e12 here before this limit).

The paper has no such limit; it is ours (issue 18). Three rules decide what it means where a
plan cannot keep it:

- **Ends above the limit.** A start (or goal) that is itself above the limit (an arm put
  near a singularity: the `singular-start` fault) must still be left (or reached): states
  within `exempt_rad` (max-norm, joint space) of such an end are exempt, so a path leaves the
  singular region the shortest way and keeps the limit from there on.
- **Ends on different branches.** The singular sets (wrist sin q5 = 0, elbow sin q3 = 0,
  shoulder: the wrist over the base axis) split joint space into cells (the IK branches); a
  start and a goal on different branches (`branch_signs`) cannot be joined without crossing
  one. The limit is then not applied
  (`applies` is False, and the plan's stats say so) rather than failing a plan that the rest
  of the loop asked for (its goal's IK branch is the loop's choice).
- **Edges.** The condition number has no Lipschitz bound of the kind the distance
  certificate uses (it is unbounded near the singular set), so edges are sampled every
  `step_rad` (max-norm) and every sample must keep the limit: a check at a resolution, not
  a certificate. At 0.05 rad a crossing of the wrist singularity, whose band above 1e4 is
  about 0.16 rad wide in q5, always puts samples inside the band.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from takeapart.robots.singularity import SingularityMeasure

DEFAULT_MAX_CONDITION = 1e4
"""The default limit of the loop's plans (`takeapart run --max-condition`)."""

EXEMPT_RAD = 0.2
STEP_RAD = 0.05


def branch_signs(measure: SingularityMeasure, q: np.ndarray) -> tuple[int, int, int]:
    """(wrist, elbow, shoulder) branch of a configuration: the signs of sin q5, sin q3 and
    of the shoulder factor of det J. A UR arm's det J factors as s3 s5 times a shoulder term
    (a2 c2 + a3 c23 + d5 s234, up to constants), each zero on one singular set, so the sign
    of det J / (s3 s5) is the shoulder's branch."""
    q = np.asarray(q, dtype=float)
    s5, s3 = float(np.sign(np.sin(q[4]))), float(np.sign(np.sin(q[2])))
    det = float(np.linalg.det(measure.jacobians(q)[0]))
    return int(s5), int(s3), int(np.sign(det * s5 * s3))


@dataclass
class ConditionLimit:
    """State and edge checks of the limit for one robot (see the module docstring)."""

    measure: SingularityMeasure
    max_condition: float
    ends: list[np.ndarray] = field(default_factory=list)  # ends above the limit (exempt)
    exempt_rad: float = EXEMPT_RAD
    step_rad: float = STEP_RAD
    applies: bool = True
    note: str = ""
    samples: int = 0  # states evaluated (for the stats)

    @classmethod
    def for_query(
        cls, robot, max_condition: float, q_start: np.ndarray, goals: np.ndarray
    ) -> ConditionLimit:
        """The limit for a query from `q_start` to any of `goals` (k, 6)."""
        m = SingularityMeasure.of(robot)
        goals = np.atleast_2d(np.asarray(goals, dtype=float))
        lim = cls(m, float(max_condition))
        ends = np.vstack([np.asarray(q_start, float)[None], goals])
        cond = m.condition_numbers(ends)
        lim.ends = [e for e, c in zip(ends, cond, strict=True) if c > lim.max_condition]
        s = branch_signs(m, q_start)
        if all(branch_signs(m, g) != s for g in goals):
            lim.applies = False
            lim.note = (
                "not applied: the start and every goal lie on different wrist or elbow "
                "branches (joining them crosses a singularity)"
            )
        elif lim.ends:
            lim.note = f"{len(lim.ends)} end(s) above the limit: exempt within {lim.exempt_rad} rad"
        return lim

    def ok_states(self, Q: np.ndarray) -> np.ndarray:
        """(N,) bool: each state keeps the limit or lies in an end's exempt ball."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        if not self.applies or len(Q) == 0:
            return np.ones(len(Q), dtype=bool)
        self.samples += len(Q)
        ok = self.measure.condition_numbers(Q) <= self.max_condition
        for e in self.ends:
            ok |= np.max(np.abs(Q - e), axis=1) <= self.exempt_rad
        return ok

    def ok_edges(self, QA: np.ndarray, QB: np.ndarray) -> np.ndarray:
        """(E,) bool: the samples of each straight edge every `step_rad` keep the limit."""
        QA = np.atleast_2d(np.asarray(QA, dtype=float))
        QB = np.atleast_2d(np.asarray(QB, dtype=float))
        if not self.applies or len(QA) == 0:
            return np.ones(len(QA), dtype=bool)
        n = np.maximum(1, np.ceil(np.max(np.abs(QB - QA), axis=1) / self.step_rad)).astype(int)
        e = np.repeat(np.arange(len(QA)), n + 1)
        start = np.repeat(np.cumsum(n + 1) - (n + 1), n + 1)
        t = (np.arange(len(e)) - start) / np.repeat(n, n + 1)
        ok_s = self.ok_states(QA[e] + t[:, None] * (QB[e] - QA[e]))
        ok = np.ones(len(QA), dtype=bool)
        np.logical_and.at(ok, e, ok_s)
        return ok


def on_branch(robot, solutions, q_branch: np.ndarray) -> list[np.ndarray]:
    """Those of `solutions` (in their order) on q_branch's branch (`branch_signs`)."""
    m = SingularityMeasure.of(robot)
    want = branch_signs(m, q_branch)
    return [q for q in solutions if branch_signs(m, q) == want]


def start_branch_solutions(robot, q_start: np.ndarray, q_goal: np.ndarray) -> list[np.ndarray]:
    """The IK solutions of q_goal's TCP pose on q_start's branch (`branch_signs`), nearest
    q_goal first."""
    T = robot.kinematics.fk(q_goal)
    return on_branch(robot, robot.ik.solve_sorted(T, q_goal), q_start)


def same_branch_goal(robot, validity, q_start: np.ndarray, q_goal: np.ndarray) -> np.ndarray | None:
    """A goal configuration with q_goal's TCP pose on q_start's branch (`branch_signs`), valid
    in `validity` (before the limit is set), the one nearest q_goal; None where there is none.
    Why: a goal on another branch (the default planner's sampled IK goal, as MoveIt's) can
    only be reached through a singularity, so the limit could not be kept; the same pose on
    the start's branch can be reached within it."""
    for q in start_branch_solutions(robot, q_start, q_goal):
        if validity.is_valid(q):
            return q
    return None


def start_branch_goal_states(
    robot, validity, q_start: np.ndarray, goals: np.ndarray
) -> tuple[np.ndarray, int]:
    """The goal states (k, 6) of one pose goal (MoveIt-like goal states) that a path within
    the limit can reach, and how many were left out: those on q_start's branch; where none is,
    the first goal's pose on the start's branch (`same_branch_goal`, as for a single goal);
    where that does not exist either, all of them, none of which a path within the limit
    reaches (`ConditionLimit.for_query` says so, and `plan_motion` fails with the reason).

    Why this and not MoveIt's set as is: under the limit a goal state on another branch is a
    root from which no valid path reaches the start (every path to it crosses a singular
    set), so RRTConnect would grow a goal tree there that can never connect. MoveIt's own
    goal sampler would hand such states over (it checks each state, not its reachability) and
    the baseline would spend planning time on them; leaving them out favours the baseline,
    not the GMM-informed planner, whose single goal gets the same rule. Both planners so get
    the same validity: paths that keep the limit, to goals that such a path can reach."""
    goals = np.atleast_2d(np.asarray(goals, dtype=float))
    m = SingularityMeasure.of(robot)
    want = branch_signs(m, q_start)
    keep = np.array([branch_signs(m, g) == want for g in goals])
    if keep.any():
        return goals[keep], int((~keep).sum())
    q_b = same_branch_goal(robot, validity, q_start, goals[0])
    if q_b is not None:
        return q_b[None], len(goals)
    return goals, 0
