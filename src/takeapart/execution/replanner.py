"""The executor's planner: `plan_motion` (OMPL RRTConnect, uniform or GMM-informed) on the
robot's own scenes, its time-parameterised result as the controller's trajectory.

Each call draws its seed from one generator, so a run with the same seed asks OMPL the same
questions in the same order; what differs between runs is only what the wall clock decides
(planning time counted into simulated time).
"""

from __future__ import annotations

import numpy as np

from takeapart.execution.executor import PlannerFn, PlanRequest
from takeapart.execution.trajectory import JointTrajectory
from takeapart.learning.store import ModelStore, packaged_store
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
) -> PlannerFn:
    """A `PlannerFn` for `ReactiveExecutor`. `exact_check=False` skips the dense exact coal
    re-check of each path (the fast scene is conservative, and the monitor watches the
    execution); turn it on to certify paths against the exact scene as well."""
    rng = np.random.default_rng(seed)
    store = store if store is not None else packaged_store()

    def plan(req: PlanRequest, fast: SphereScene, exact: PlanningScene):
        # keep new paths `map_margin` clear of what the map holds (things that move), as far
        # as the start and the goal allow: an arm already close to something may still leave
        d_ends = fast.distances_batch(np.stack([req.q_start, req.q_goal])).d_map
        fast.map_margin = float(np.clip(d_ends.min() - 0.02, 0.0, map_margin))
        try:
            res = _plan(req, fast, exact)
        finally:
            fast.map_margin = 0.0
        if not res.success or res.trajectory is None:
            return None, res.reason or "planning failed"
        tr = res.trajectory
        return JointTrajectory(tr.t - tr.t[0], tr.q, tr.qd), ""

    def _plan(req: PlanRequest, fast: SphereScene, exact: PlanningScene):
        return plan_motion(
            cell,
            QueryScenes(exact, fast),
            req.robot,
            req.q_start,
            stage=req.stage,
            q_goal=req.q_goal,
            planner=planner,
            seed=int(rng.integers(2**31 - 1)),
            time_limit_s=time_limit_s,
            store=store,
            exact_check=exact_check,
            max_condition=req.max_condition,
        )

    return plan
