"""OMPL 1.7 RRTConnect, default or GMM-informed: one wiring, the sampler the only difference.

Both planners are the same `og.RRTConnect` (OMPL's defaults: range 0.2 x the space's extent,
no intermediate states) on a 6-D `RealVectorStateSpace` with the arm's joint limits, the same
state validity checker (fast scene, d_total >= d_min) and the same motion validator (a Python
`ob.MotionValidator` whose `checkMotion` certifies a whole edge in a few batched numpy calls,
`takeapart.planning.validity`). They differ only in the state sampler handed to the space
(`setStateSamplerAllocator`): uniform for the default planner, `RejectionSampler` or
`EfficientSampler` for the GMM-informed one (`takeapart.planning.samplers`). Set-up follows
shared/STACK.md: the motion validator and the planner are set before `ss.setup()`, every
Python object OMPL calls is kept referenced by this class.

Goals. A single joint goal is an `ob.GoalState`, as before. Several joint goals (a pose goal
under the MoveIt-like policy, `takeapart.planning.goals.moveit_goal_states`) are an
`ob.GoalStates` holding them in the order given (the caller draws that order from the query's
seeded rng). This follows MoveIt's ompl_interface: a pose goal becomes a
`ConstrainedGoalSampler` (an OMPL `GoalLazySamples`) whose IK samples become goal states,
and OMPL's RRTConnect takes goal states as roots of its goal tree while it runs (`solve`: when
the goal tree is empty or `pis_.getSampledGoalsCount() < tGoal_->size() / 2` it calls
`pis_.nextGoal()`; `GoalStates::sampleGoal` hands the states out in order). The first tree
connection wins, whichever root it reached. `GoalStates` rather than `GoalLazySamples`: the
lazy sampler runs its sampling function on a second thread that calls back into Python
(non-deterministic interleaving with the planner's thread, and the GIL round trips); with the
IK solutions known analytically up front, the states and their order are the same as the
lazy sampler's would be, without the thread. `goal_roots` (from the planner data) and
`reached_goal` say which roots the tree had and which one the path ends at.

Simplification is MoveIt's default: `SimpleSetup::simplifySolution` (OMPL's
`PathSimplifier::simplify`: reduceVertices, collapseCloseVertices, shortcutPath, then
smoothBSpline and checkAndRepair), with every motion it tries checked by the same motion
validator. The simplified path is re-checked densely by the caller before it is accepted.

Randomness. OMPL's own generators (the path simplifier's, each sampler's C++ base) take their
seeds from a process-wide seed generator. `seed_ompl(seed)` re-seeds that generator right
before each query's objects are built (OMPL logs that "random number generation already
started" and re-seeds anyway; the log is silenced for that call), so the objects of a query get
the same seeds whatever ran before in the process. The samplers draw from a numpy Generator.
Hence a query is reproducible from its seed as long as no time limit cuts planning or
simplification short (a timeout depends on the machine's speed).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from takeapart.planning.samplers import SamplerAllocator, SamplerStats
from takeapart.planning.validity import FastValidity


def seed_ompl(seed: int) -> None:
    """Re-seed OMPL's process-wide seed generator (seed > 0 required by OMPL)."""
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        ou.RNG.setSeed(int(seed) % (2**31 - 2) + 1)
    finally:
        ou.setLogLevel(level)


class BatchedMotionValidator(ob.MotionValidator):
    """`checkMotion(s1, s2)`: the certified batched edge check of `FastValidity`."""

    def __init__(self, si: ob.SpaceInformation, validity: FastValidity):
        super().__init__(si)
        self.validity = validity
        self.calls = 0

    def checkMotion(self, s1, s2, *args) -> bool:  # noqa: N802 - OMPL's name
        self.calls += 1
        a = np.array([s1[0], s1[1], s1[2], s1[3], s1[4], s1[5]])
        b = np.array([s2[0], s2[1], s2[2], s2[3], s2[4], s2[5]])
        return self.validity.check_edge(a, b)


@dataclass(frozen=True, eq=False)
class SolveResult:
    solved: bool
    status: str
    path: np.ndarray  # (n, 6) waypoints, empty when not solved
    seconds: float


def path_to_numpy(path: og.PathGeometric) -> np.ndarray:
    n = path.getStateCount()
    out = np.empty((n, 6))
    for j in range(n):
        s = path.getState(j)
        for i in range(6):
            out[j, i] = s[i]
    return out


class RRTConnectQuery:
    """One query's OMPL objects: space, validity, motion validator, sampler, RRTConnect."""

    def __init__(
        self,
        validity: FastValidity,
        q_start: np.ndarray,
        q_goal: np.ndarray,
        make_sampler: Callable[[ob.StateSpace], ob.StateSampler],
        seed: int,
        planner_range: float | None = None,
    ):
        if ou.getLogLevel() < ou.LOG_WARN:
            ou.setLogLevel(ou.LOG_WARN)  # OMPL's per-solve info lines would flood stderr
        seed_ompl(seed)
        self.validity = validity
        space = ob.RealVectorStateSpace(6)
        bounds = ob.RealVectorBounds(6)
        for i in range(6):
            bounds.setLow(i, float(validity.lower[i]))
            bounds.setHigh(i, float(validity.upper[i]))
        space.setBounds(bounds)
        self.allocator = SamplerAllocator(make_sampler)
        self.space = space
        self.ss = og.SimpleSetup(space)
        self._checker = ob.StateValidityCheckerFn(self._is_valid)
        self.ss.setStateValidityChecker(self._checker)
        si = self.ss.getSpaceInformation()
        self.motion_validator = BatchedMotionValidator(si, validity)
        si.setMotionValidator(self.motion_validator)
        self.planner = og.RRTConnect(si)
        if planner_range is not None:
            self.planner.setRange(float(planner_range))
        self.ss.setPlanner(self.planner)
        goals_q = np.atleast_2d(np.asarray(q_goal, dtype=float))
        if goals_q.ndim != 2 or goals_q.shape[1] != 6 or len(goals_q) == 0:
            raise ValueError(f"q_goal must be (6,) or (n, 6), got {np.shape(q_goal)}")
        self.goals_q = goals_q
        start = ob.State(space)
        for i in range(6):
            start[i] = float(q_start[i])
        states = [start]
        for qg in goals_q:
            g = ob.State(space)
            for i in range(6):
                g[i] = float(qg[i])
            states.append(g)
        if len(goals_q) == 1:
            self.ss.setStartAndGoalStates(start, states[1])
            self.goal = None
        else:
            self.ss.setStartState(start)
            self.goal = ob.GoalStates(si)
            for g in states[1:]:
                self.goal.addState(g)  # copied by OMPL, in the order given
            self.ss.setGoal(self.goal)
        self._states = states
        self.ss.setup()
        # after setup: the space's sanity checks in setup draw about 100 states from OMPL's
        # own sampler; RRTConnect allocates its sampler at the first solve, from this one
        space.setStateSamplerAllocator(self.allocator.allocator)
        self.validity_calls = 0

    def _is_valid(self, state) -> bool:
        self.validity_calls += 1
        q = np.array([state[0], state[1], state[2], state[3], state[4], state[5]])
        return self.validity.is_valid(q)

    def solve(self, time_limit_s: float) -> SolveResult:
        t0 = time.perf_counter()
        status = self.ss.solve(float(time_limit_s))
        dt = time.perf_counter() - t0
        exact = bool(status) and self.ss.haveExactSolutionPath()
        path = path_to_numpy(self.ss.getSolutionPath()) if exact else np.zeros((0, 6))
        return SolveResult(exact, str(status.asString()), path, dt)

    def goal_roots(self) -> int:
        """How many goal states are roots of RRTConnect's goal tree (its planner data)."""
        pd = ob.PlannerData(self.ss.getSpaceInformation())
        self.planner.getPlannerData(pd)
        return int(pd.numGoalVertices())

    def goal_index(self, q: np.ndarray, tol: float = 1e-9) -> int | None:
        """Index of the given goal state that configuration q is (None if none)."""
        d = np.abs(self.goals_q - np.asarray(q, dtype=float)).max(axis=1)
        i = int(np.argmin(d))
        return i if d[i] <= tol else None

    def simplify(self, time_limit_s: float) -> tuple[np.ndarray, float]:
        """MoveIt's default simplification of the solution; (waypoints, seconds)."""
        t0 = time.perf_counter()
        self.ss.simplifySolution(float(time_limit_s))
        dt = time.perf_counter() - t0
        return path_to_numpy(self.ss.getSolutionPath()), dt

    def sampler_stats(self) -> SamplerStats:
        return self.allocator.stats()
