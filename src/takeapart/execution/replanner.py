"""The executor's planner: `plan_motion` (OMPL RRTConnect, uniform or GMM-informed) on the
robot's own scenes, its time-parameterised result as the controller's trajectory.

Each call draws its seed from one generator, so a run with the same seed asks OMPL the same
questions in the same order; what differs between runs is only what the wall clock decides
(planning time counted into simulated time).

Goal states (`PlanRequest.goal_states`, the loop's MoveIt-like policy for a pose goal): every
plan of the motion, the replans included, is offered the whole set as goal-tree roots, as
MoveIt does: a replan (`plan_execution`'s replanning, or a new `move_group` request after a
stop) plans the same `MotionPlanRequest` again, whose pose goal constraint its goal sampler
turns into goal states afresh; it does not keep the state the previous path ended at. Here a
replan re-offers the motion's set in a new random order (one `rng.permutation` of the
planner's stream: MoveIt's fresh IK samples come in a new order), each state re-checked in the
scene as it is now (`planning.problem`), so a replan may end at another goal state than the
first plan; the executor then holds the one the accepted plan ends at as the motion's goal.
"""

from __future__ import annotations

import numpy as np

from takeapart.execution.executor import PlannerFn, PlanRequest
from takeapart.execution.trajectory import JointTrajectory
from takeapart.learning.store import ModelStore
from takeapart.planning.planner import plan_motion
from takeapart.planning.queries import QueryScenes
from takeapart.planning.scene import PlanningScene
from takeapart.planning.sphere_scene import SphereScene
from takeapart.world.cell import Cell


def make_planner(
    cell: Cell,
    planner: str = "gmm",
    seed: int = 0,
    store: ModelStore | None = None,
    time_limit_s: float = 2.0,
    exact_check: bool = False,
    map_margin: float = 0.10,
    sampler: str = "efficient",
) -> PlannerFn:
    """A `PlannerFn` for `ReactiveExecutor`. `exact_check=False` skips the dense exact coal
    re-check of each path (the fast scene is conservative, and the monitor watches the
    execution); turn it on to certify paths against the exact scene as well. `sampler`: the
    GMM-informed planner's (`planning.planner.SAMPLER_MODES`: "efficient", our
    joint-interpolation variant, or "region", the paper's Algorithm 1); the default planner's
    is uniform whatever it says."""
    rng = np.random.default_rng(seed)
    # store None: the search path (`store.model_stores()`: the folders of --models, then the
    # packaged models), as `check_models` looked them up before the run; the packaged store
    # alone here left a run's --models unused by its planner

    def plan(req: PlanRequest, fast: SphereScene, exact: PlanningScene):
        # keep new paths `map_margin` clear of what the map holds (things that move), as far
        # as the start and the goal allow: an arm already close to something may still leave
        goals = _goal_states(req)
        d_ends = fast.distances_batch(np.vstack([req.q_start[None], goals])).d_map
        # the margin the start and the best goal allow (a goal closer is then left out)
        d_allowed = min(d_ends[0], d_ends[1:].max())
        fast.map_margin = float(np.clip(d_allowed - 0.02, 0.0, map_margin))
        try:
            res = _plan(req, fast, exact, goals)
        finally:
            fast.map_margin = 0.0
        if not res.success or res.trajectory is None:
            return None, res.reason or "planning failed"
        tr = res.trajectory
        return JointTrajectory(tr.t - tr.t[0], tr.q, tr.qd), ""

    def _goal_states(req: PlanRequest) -> np.ndarray:
        """(n, 6): the request's goal states (a replan: in a new order), or its one goal."""
        if req.goal_states is None:
            return np.asarray(req.q_goal, float)[None]
        Q = np.asarray(req.goal_states, float)
        return Q[rng.permutation(len(Q))] if req.replan and len(Q) > 1 else Q

    def _plan(req: PlanRequest, fast: SphereScene, exact: PlanningScene, goals: np.ndarray):
        return plan_motion(
            cell,
            QueryScenes(exact, fast),
            req.robot,
            req.q_start,
            stage=req.stage,
            q_goal=goals if req.goal_states is not None else req.q_goal,
            planner=planner,
            sampler=sampler,
            seed=int(rng.integers(2**31 - 1)),
            time_limit_s=time_limit_s,
            store=store,
            exact_check=exact_check,
            max_condition=req.max_condition,
        )

    return plan
