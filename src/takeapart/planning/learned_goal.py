"""The learned goal branch: the IK branch of a pose goal that the demonstrations took.

Written by hand: no library chooses among a UR arm's IK branches from demonstrations.

A UR arm reaches a pose on up to eight branches, told apart by three signs
(`condition_limit.branch_signs`): the wrist (sin q5), the elbow (sin q3) and the shoulder (det J
/ (s3 s5)). Each sign changes only across a singular set, so a motion that keeps clear of the
singularities keeps its branch. The nearest-IK rule takes the valid branch nearest the start
in joint space, and nothing that the demonstrations showed enters that choice. A TCP path cannot
tell which branch the demonstrator's arm was on, since every branch puts the tool on the same
path. Its joint configurations can. So the demonstrations carry them (`Demonstration.q`), and
the model keeps each demonstration's final configuration (`train.goal_configurations`, stored
with the TP-GMM).

The rule. Take the branch of each valid candidate, one per branch at its 2 pi shift nearest the
start (`goals`). Count the demonstrations that ended on that branch, and take the candidate
with the most. Ties, a model without configurations, or a model none of whose branches is
valid here go to the nearest valid candidate, which is the nearest-IK rule. Examples are an
elbow-down approach under a shelf, or a wrist kept unflipped where the nearest solution flips
it: whatever posture the demonstrator kept, the planner's goal keeps it too.

Why the branch, and not the configuration. A new query's goal lies elsewhere, so the
demonstrated joint values do not carry over: the base joint turns with the goal. The posture
does carry over. Over a discrete branch, the categorical distribution of the demonstrations'
final branches is the distribution of their final configurations, reduced to what transfers.
The issue's "GMM over the final configurations" becomes, on that discrete space, these
counts.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from takeapart.planning.condition_limit import branch_signs
from takeapart.robots.singularity import SingularityMeasure
from takeapart.world.cell import Cell, CellRobot

if TYPE_CHECKING:
    from takeapart.learning.store import ModelStore

Branch = tuple[int, int, int]  # (wrist, elbow, shoulder) signs


def branches_of(measure: SingularityMeasure, Q: np.ndarray) -> list[Branch]:
    """The branch of each configuration of `Q` (n, 6)."""
    return [branch_signs(measure, q) for q in np.asarray(Q, dtype=float).reshape(-1, 6)]


def demonstrated_branches(measure: SingularityMeasure, goal_q: np.ndarray | None) -> Counter:
    """How many demonstrations ended on each branch (empty without configurations)."""
    if goal_q is None or len(goal_q) == 0:
        return Counter()
    return Counter(branches_of(measure, goal_q))


def scorer(robot: CellRobot, goal_q: np.ndarray | None) -> Callable[[np.ndarray], np.ndarray]:
    """The goal rule's score of candidate configurations (n, 6) for `robot`: the number of
    demonstrations (of `goal_q`, their final configurations) that ended on each one's branch
    (`goals.learned_valid` takes the highest, ties to the nearest)."""
    measure = SingularityMeasure.of(robot)
    counts = demonstrated_branches(measure, goal_q)

    def score(Q: np.ndarray) -> np.ndarray:
        if not counts:
            return np.zeros(len(np.asarray(Q).reshape(-1, 6)))
        return np.array([counts.get(b, 0) for b in branches_of(measure, Q)], dtype=float)

    return score


def store_scorer(
    cell: Cell, robot: str, stage: str, store: ModelStore | None = None
) -> Callable[[np.ndarray], np.ndarray]:
    """`scorer` for `robot` of `cell` with the final configurations of its model of `stage`
    (`guidance.choose_model`: `store`, else the search path, as the loop's planner)."""
    from takeapart.planning.guidance import choose_model

    return scorer(cell.robot(robot), choose_model(cell, robot, stage, store).goal_q)
