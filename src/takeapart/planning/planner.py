"""`plan_motion`: one planning query, default or GMM-informed RRTConnect, end to end.

    problem (start valid, goal by the IK rule)        takeapart.planning.problem
    guidance (GMM only: TP-GMM -> Q, sampler)         takeapart.planning.guidance, .samplers
    RRTConnect                                        takeapart.planning.ompl_planner
    simplification (MoveIt's default)                 takeapart.planning.ompl_planner
    dense re-check of the accepted path               takeapart.planning.validity
    time parameterisation (toppra, 125 Hz, verified)  takeapart.planning.timing
    metrics (+ exact dense re-check, coal)            takeapart.planning.metrics

Timing: `planning_s` is the wall time from the start of the query to RRTConnect's solution:
problem set-up, the GMM reproduction and region (GMM only), the OMPL set-up and the solve.
`simplify_s` is `simplifySolution`. `verify_s` (the fast-scene re-check of the simplified path)
and `timing_s` (toppra) are reported apart, and the exact re-check and the metrics are not
timed as part of the query (they are for reports and tests).

If the simplified path fails the re-check (OMPL's B-spline smoothing and checkAndRepair are the
suspects, shared/STACK.md), the raw RRTConnect path is used instead and the result says so. If
the exact re-check of the final path finds a state closer than d_min minus half the validator's
resolution (which the conservative fast scene and the certified edges make impossible), the
query fails with reason `exact_recheck_failed` instead of returning the path.

Reproducibility: from `seed` (numpy Generator for the samplers, OMPL re-seeded per query, see
`ompl_planner`), identical results as long as no time limit is hit.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from takeapart.learning.region import RegionQ
from takeapart.learning.store import ModelStore
from takeapart.learning.tpgmm import TPGMM
from takeapart.planning.condition_limit import (
    ConditionLimit,
    branch_signs,
    same_branch_goal,
    start_branch_goal_states,
    start_branch_solutions,
)
from takeapart.planning.guidance import choose_model, query_frames, region_for
from takeapart.planning.learned_goal import scorer
from takeapart.planning.metrics import PathMetrics, fraction_in_region, path_metrics
from takeapart.planning.ompl_planner import RRTConnectQuery
from takeapart.planning.problem import (
    GOAL_POLICIES,
    PlanningProblem,
    ProblemError,
    describe_nearest,
    make_problem,
)
from takeapart.planning.q_constraint import ConstrainedValidity, RegionConstraint
from takeapart.planning.queries import QueryScenes
from takeapart.planning.reach import densify
from takeapart.planning.samplers import (
    DEFAULT_UNIFORM_SHARE,
    EfficientSampler,
    RegionSampler,
    RejectionSampler,
    UniformSampler,
)
from takeapart.planning.timing import TimedTrajectory, TimingError, time_parameterise
from takeapart.planning.validity import DEFAULT_D_MIN, FastValidity
from takeapart.robots.singularity import SingularityMeasure
from takeapart.world.cell import Cell

PLANNERS = ("gmm", "default")
LEARNED_SHARE = 0.5
"""The learned goal branch's share of a query's time limit where other branches are valid:
when it finds no path, MoveIt's goal states (every valid branch) get the rest."""
SAMPLER_MODES = ("efficient", "rejection", "region")
ALGORITHM1_SAMPLER = "region"
"""Algorithm 1 as the paper has it: samples in Q, edges and shortcuts kept in Q
(`q_constraint`). `plan_motion`'s default stays "efficient" (our joint-interpolation variant)
so that the loop's results do not change until it asks for this one."""
Q_CONSTRAINED_SHARE = 0.5  # of the time limit for the search in Q' before it is relaxed
Q_DROP_TOLERANCE = 0.02  # in-Q share lost by simplification before it is reported


@dataclass(frozen=True, eq=False)
class PlanResult:
    """One query's outcome; `to_dict()` gives the `takeapart plan --json` object."""

    success: bool
    reason: str | None
    planner: str
    sampler: str | None
    robot: str
    stage: str
    seed: int | None
    planning_s: float
    simplify_s: float
    verify_s: float = 0.0
    timing_s: float = 0.0
    guidance_s: float = 0.0
    planning_cpu_s: float | None = None  # process CPU time (steadier than wall on a busy box)
    simplify_cpu_s: float | None = None
    problem: PlanningProblem | None = None
    raw_path: np.ndarray | None = None
    path: np.ndarray | None = None  # the accepted (simplified) waypoints
    trajectory: TimedTrajectory | None = None
    metrics: PathMetrics | None = None
    in_q_raw: float | None = None
    in_q_simplified: float | None = None
    simplification_left_q: bool | None = None
    simplified_rejected: bool = False
    model_source: str | None = None
    region: RegionQ | None = None
    stats: dict = field(default_factory=dict)

    @property
    def query_s(self) -> float:
        return self.planning_s + self.simplify_s

    def to_dict(self) -> dict:
        m = self.metrics
        d = {
            "success": self.success,
            "reason": self.reason,
            "planner": self.planner,
            "sampler": self.sampler,
            "robot": self.robot,
            "stage": self.stage,
            "seed": self.seed,
            "planning_s": self.planning_s,
            "simplify_s": self.simplify_s,
            "verify_s": self.verify_s,
            "timing_s": self.timing_s,
            "guidance_s": self.guidance_s,
            "planning_cpu_s": self.planning_cpu_s,
            "simplify_cpu_s": self.simplify_cpu_s,
            "path_length_m": None if m is None else m.path_length_m,
            "joint_length_rad": None if m is None else m.joint_length_rad,
            "duration_s": None if m is None else m.duration_s,
            "min_clearance_m": None if m is None else m.min_clearance_m,
            "clearance_source": None if m is None else m.clearance_source,
            "manipulability": None if m is None else m.to_dict()["manipulability"],
            "n_waypoints_raw": None if self.raw_path is None else int(len(self.raw_path)),
            "n_waypoints": None if self.path is None else int(len(self.path)),
            "in_q_raw": self.in_q_raw,
            "in_q_simplified": self.in_q_simplified,
            "simplification_left_q": self.simplification_left_q,
            "simplified_rejected": self.simplified_rejected,
            "model_source": self.model_source,
            "trajectory": None if self.trajectory is None else self.trajectory.to_dict(),
            "stats": self.stats,
        }
        p = self.problem
        if p is not None:
            d["q_start"] = p.q_start.tolist()
            d["q_goal"] = p.q_goal.tolist()
            d["goal_policy"] = p.goal_policy
            d["goal_states"] = int(len(p.goal_states))
            if p.goal is not None:
                d["goal"] = {
                    "ik_branches": p.goal.n_candidates,
                    "valid_branches": p.goal.n_valid,
                    "chosen_rank": p.goal.branch_rank,
                    "distance_rad": p.goal.distance_rad,
                }
        if self.path is not None:
            d["path"] = np.round(self.path, 6).tolist()
        return json_safe(d)


def json_safe(obj):
    """Non-finite floats (NaN, inf) become None, recursively: results are strict JSON."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def _others(scenes: QueryScenes) -> dict[str, np.ndarray]:
    return {name: scenes.exact.replica_state(name) for name in scenes.exact.replicas}


def _other_branch_reason(robot, validity, problem, exact, max_condition: float) -> str:
    """Why a query under the condition limit has no goal it can reach: the goal pose on the
    start's branch is out of reach, or it collides (named with its nearest pair: the map's,
    where something that moves stands there)."""
    same = start_branch_solutions(robot, problem.q_start, problem.q_goal)
    head = (f"every goal state lies on another wrist, elbow or shoulder branch than the start "
            f"(joining them crosses a singularity, above the condition-number limit "
            f"{max_condition:g})")  # fmt: skip
    if not same:
        return f"goal_other_branch: {head}; the goal pose has no IK solution on the start's branch"
    return (f"goal_in_collision: {head}; on the start's branch the goal pose violates d_min = "
            f"{validity.d_min} m{describe_nearest(exact, same[0])}")  # fmt: skip


def plan_motion(
    cell: Cell,
    scenes: QueryScenes,
    robot: str,
    q_start: np.ndarray,
    *,
    stage: str,
    T_goal: np.ndarray | None = None,
    q_goal: np.ndarray | None = None,
    planner: str = "gmm",
    sampler: str = "efficient",
    seed: int | None = None,
    rng: np.random.Generator | None = None,
    time_limit_s: float = 2.0,
    simplify_time_s: float = 1.0,
    d_min: float = DEFAULT_D_MIN,
    model: TPGMM | None = None,
    region: RegionQ | None = None,
    store: ModelStore | None = None,
    uniform_share: float = DEFAULT_UNIFORM_SHARE,
    exact_check: bool = True,
    time_parameterise_path: bool = True,
    goal_policy: str = "nearest",
    max_condition: float | None = None,
    goal_q: np.ndarray | None = None,
) -> PlanResult:
    """Plan robot `robot` from `q_start` to the TCP pose `T_goal` (or the configuration
    `q_goal`) in `scenes` (the exact and the fast scene of that robot, kept in step by the
    caller). `planner` 'default' (uniform sampler) or 'gmm' (`sampler` 'efficient' or
    'rejection'; the region Q from `region`, else from `model`, else from the store's model
    for (robot, stage) with the synthetic stand-in as fallback). `goal_policy` turns a pose
    goal into joint goals (`problem.GOAL_POLICIES`: "nearest", "sampled", "moveit":
    MoveIt's goal states, several goal-tree roots, the first connection wins; the result's
    problem then holds the goal state the accepted path ends at; or "learned", for either
    planner: the branch the model's demonstrations ended on, `learned_goal`, from `goal_q`
    (their final configurations (n, 6)) or else the store's model of (robot, stage); the
    nearest valid branch where there are none; with other valid branches and no
    `max_condition`, MoveIt's goal states once it has found no path in `LEARNED_SHARE` of
    the time, `stats["goal_fell_back"]`). `q_goal` (n, 6): goal
    states drawn by the caller (the closed loop's "moveit" policy), planned to the same way.
    With `max_condition`, goal states on another branch than the start's are left out
    (`condition_limit.start_branch_goal_states`). Never raises for a bad query: the result
    says why (`reason`)."""
    if planner not in PLANNERS:
        raise ValueError(f"planner {planner!r}: expected one of {PLANNERS}")
    if planner == "gmm" and sampler not in SAMPLER_MODES:
        raise ValueError(f"sampler {sampler!r}: expected one of {SAMPLER_MODES}")
    if goal_policy not in GOAL_POLICIES:
        raise ValueError(f"goal policy {goal_policy!r}: expected one of {GOAL_POLICIES}")
    if rng is None:
        rng = np.random.default_rng(seed)
    ompl_seed = int(seed) if seed is not None else int(rng.integers(1, 2**31 - 2))
    mode = sampler if planner == "gmm" else None
    t0 = time.perf_counter()
    c0 = time.process_time()
    validity = FastValidity(scenes.fast, d_min)
    r = cell.robot(robot)

    def failed(reason: str, problem=None, **kw) -> PlanResult:
        return PlanResult(
            False, reason, planner, mode, robot, stage, seed,
            kw.pop("planning_s", time.perf_counter() - t0), kw.pop("simplify_s", 0.0),
            problem=problem, stats={"checks": vars(validity.stats).copy()}, **kw,
        )  # fmt: skip

    model_source = None
    branch_score = None
    if goal_policy == "learned" and T_goal is not None:
        # the goal branch the demonstrations took: their final configurations come with the
        # store's model (a model or region handed in has none unless `goal_q` is given)
        if goal_q is None and model is None and region is None:
            choice = choose_model(cell, robot, stage, store)
            model, model_source, goal_q = choice.model, choice.source, choice.goal_q
        branch_score = scorer(r, goal_q)
    try:
        problem = make_problem(
            r, validity, q_start, stage=stage, T_world_goal=T_goal, q_goal=q_goal,
            exact=scenes.exact, goal_policy=goal_policy, rng=rng, branch_score=branch_score,
        )  # fmt: skip
    except ProblemError as exc:
        return failed(f"{exc.reason}: {exc.message}", model_source=model_source)
    limit_stats = None
    moved_goal = False
    if max_condition is not None:
        meas = SingularityMeasure.of(r)
        start_branch = branch_signs(meas, problem.q_start)
        dropped = 0
        if problem.q_goals is not None:
            # several goal states: those a path within the limit can reach (`condition_limit`)
            kept, dropped = start_branch_goal_states(r, validity, problem.q_start, problem.q_goals)
            if dropped:
                moved_goal = len(kept) == 1 and not any(
                    np.array_equal(kept[0], g) for g in problem.q_goals
                )
                problem = dataclasses.replace(problem, q_goal=kept[0], q_goals=kept)
        elif branch_signs(meas, problem.q_goal) != start_branch:
            # the goal's pose on the start's branch: reachable within the limit
            q_b = same_branch_goal(r, validity, problem.q_start, problem.q_goal)
            if q_b is not None:
                problem = dataclasses.replace(problem, q_goal=q_b)
                moved_goal = True
        lim = ConditionLimit.for_query(r, max_condition, problem.q_start, problem.goal_states)
        if not lim.applies:
            # every goal left lies on another branch: no path keeps the limit (it would cross
            # a singular set, where the condition number is unbounded); the caller waits and
            # plans again (a goal blocked by something that moves names the map) or gives up
            return failed(_other_branch_reason(r, validity, problem, scenes.exact, max_condition),
                          problem)  # fmt: skip
        validity.condition = lim
        validity.clear_cache()  # edges checked while the problem was set up
        limit_stats = {"max_condition": lim.max_condition, "applies": lim.applies,
                       "note": lim.note, "goal_to_start_branch": moved_goal,
                       "goal_states_other_branch": dropped}  # fmt: skip

    # -- guidance and sampler ---------------------------------------------------------------
    tg = time.perf_counter()
    if planner == "default":

        def make(space):
            return UniformSampler(space, r.params.lower, r.params.upper, rng)

    else:
        if region is None:
            if model is None:
                choice = choose_model(cell, robot, stage, store)
                model, model_source = choice.model, choice.source
            elif model_source is None:
                model_source = "given model"
            frames = query_frames(
                cell, robot, problem.T_world_start, problem.T_world_goal, _others(scenes)
            )
            region = region_for(model, frames)
        else:
            model_source = "given region"
        if sampler == "rejection":

            def make(space):
                return RejectionSampler(space, r, region, rng, uniform_share)

        else:
            cls = RegionSampler if sampler == "region" else EfficientSampler

            def make(space):
                return cls(
                    space, r, region, validity, problem.q_start, problem.q_goal, rng,
                    uniform_share,
                )  # fmt: skip

    plan_validity = validity
    constrained = None
    if planner == "gmm" and sampler == "region":
        constraint = RegionConstraint(r, region, problem.q_start, problem.q_goal)
        constrained = plan_validity = ConstrainedValidity(validity, constraint)
    guidance_s = time.perf_counter() - tg
    # the learned branch gets LEARNED_SHARE of the time where other branches are valid; then
    # MoveIt's goal states (every valid branch a goal-tree root) get the rest
    fallback = (problem.goal_policy == "learned" and max_condition is None
                and problem.goal.n_valid >= 2)  # fmt: skip
    first_limit = time_limit_s * (LEARNED_SHARE if fallback else 1.0)
    budget = first_limit * (Q_CONSTRAINED_SHARE if constrained is not None else 1.0)
    query = RRTConnectQuery(plan_validity, problem.q_start, problem.goal_states, make, ompl_seed)
    solved = query.solve(budget)
    q_relaxed = goal_fell_back = False
    if constrained is not None and not solved.solved:
        # no path in Q' within its share: search again without the constraint ("as far as
        # validity allows"), the same sampler, the rest of the time limit
        q_relaxed = True
        constrained = None
        query = RRTConnectQuery(validity, problem.q_start, problem.goal_states, make, ompl_seed)
        solved = query.solve(max(first_limit - budget, 1e-3))
    if fallback and not solved.solved:
        goal_fell_back = True
        problem = make_problem(r, validity, q_start, stage=stage, T_world_goal=T_goal,
                               exact=scenes.exact, goal_policy="moveit", rng=rng)  # fmt: skip
        query = RRTConnectQuery(validity, problem.q_start, problem.goal_states, make, ompl_seed)
        solved = query.solve(max(time_limit_s - (time.perf_counter() - t0), 1e-3))
    planning_s = time.perf_counter() - t0
    planning_cpu_s = time.process_time() - c0
    stats = {
        "checks_planning": vars(validity.stats).copy(),
        "motion_validator_calls_planning": query.motion_validator.calls,
        "goal_policy": problem.goal_policy,
        "goal_states": int(len(problem.goal_states)),
        "goal_roots": query.goal_roots(),
        "goal_demonstrations": None if branch_score is None else
        (0 if goal_q is None else int(len(goal_q))),
        "q_constrained": sampler == "region" and planner == "gmm",
        "q_relaxed": q_relaxed,
        "goal_fell_back": goal_fell_back,
        "condition_limit": limit_stats,
    }
    if not solved.solved:
        res = failed(
            f"no_solution: RRTConnect found no path within {time_limit_s} s ({solved.status})",
            problem,
            planning_s=planning_s,
            guidance_s=guidance_s,
            planning_cpu_s=planning_cpu_s,
            model_source=model_source,
            region=region,
        )
        res.stats.update(stats)
        return res

    c1 = time.process_time()
    path, simplify_s = query.simplify(simplify_time_s)
    simplify_cpu_s = time.process_time() - c1
    tv = time.perf_counter()
    ok, _ = validity.check_path(path)
    if ok and constrained is not None and not constrained.in_q(path):
        ok = False  # the simplified path left Q' (B-spline smoothing): keep the raw one
        stats["simplified_left_q"] = True
    rejected = False
    if not ok:
        rejected = True
        path = solved.path
        ok, _ = validity.check_path(path)
    verify_s = time.perf_counter() - tv
    if problem.q_goals is not None:
        # several goal states: the problem's goal is the one the accepted path ends at (the
        # simplifier may move the end to another goal state, OMPL's findBetterGoal)
        reached = query.goal_index(path[-1])
        stats["reached_goal"] = reached
        if reached is not None:
            problem = dataclasses.replace(problem, q_goal=problem.q_goals[reached])
    stats["checks_total"] = vars(validity.stats).copy()
    stats["motion_validator_calls"] = query.motion_validator.calls
    stats["validity_calls"] = query.validity_calls
    sst = query.sampler_stats()
    stats["sampler"] = {**vars(sst), "acceptance": sst.acceptance}
    common = dict(
        planning_s=planning_s, simplify_s=simplify_s, guidance_s=guidance_s,
        planning_cpu_s=planning_cpu_s, simplify_cpu_s=simplify_cpu_s,
        model_source=model_source, region=region,
    )  # fmt: skip
    if not ok:
        res = failed("recheck_failed: neither the simplified nor the raw path re-checks",
                     problem, **common)  # fmt: skip
        res.stats.update(stats)
        return res

    in_q_raw = in_q_simp = left_q = None
    if region is not None:
        in_q_raw = fraction_in_region(r, region, solved.path, validity.R)
        in_q_simp = fraction_in_region(r, region, path, validity.R)
        left_q = bool(in_q_simp < in_q_raw - Q_DROP_TOLERANCE)
    if constrained is not None:
        # the share in the planning constraint Q' (Q, the GMR tube and the entry balls)
        dense = densify(path, validity.R, 0.01)
        stats["in_q_constraint"] = float(constrained.constraint.contains(dense).mean())

    # -- time parameterisation --------------------------------------------------------------
    tt = time.perf_counter()
    traj = None
    duration = float("nan")
    if time_parameterise_path:
        try:
            traj = time_parameterise(
                path,
                r.params.velocity_limits,
                r.params.acceleration_limits,
                check=lambda q: validity.check_path(q)[0],
            )
            duration = traj.duration_s
        except TimingError as exc:
            res = failed(f"timing_failed: {exc}", problem, **common)
            res.stats.update(stats)
            return res
    timing_s = time.perf_counter() - tt

    # -- metrics and the exact re-check -------------------------------------------------------
    fast_clear = float(validity.d_total(path).min()) if not exact_check else None
    metrics = path_metrics(
        r, path, validity.R, duration, exact=scenes.exact if exact_check else None,
        fast_clearance=fast_clear,
    )  # fmt: skip
    base = dict(
        problem=problem, raw_path=solved.path, path=path, trajectory=traj, metrics=metrics,
        in_q_raw=in_q_raw, in_q_simplified=in_q_simp, simplification_left_q=left_q,
        simplified_rejected=rejected, stats=stats, verify_s=verify_s, timing_s=timing_s,
    )  # fmt: skip
    if exact_check and metrics.min_clearance_m < d_min - 0.5 * validity.resolution_m - 1e-6:
        return PlanResult(
            False,
            f"exact_recheck_failed: exact clearance {metrics.min_clearance_m:.4f} m "
            f"below d_min = {d_min} m",
            planner, mode, robot, stage, seed, **common, **base,
        )  # fmt: skip
    return PlanResult(True, None, planner, mode, robot, stage, seed, **common, **base)
