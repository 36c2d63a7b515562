"""Planning figures: the default against the GMM-informed RRTConnect on a fixed query set.

The query set (case study III's cell and allocation, case study I's shared workspace): every
enabled component with the robot whose tool takes it (r1: cable, busbar, service plug; r2: the
three leaf cells), both stages (pick: observation -> pre-grasp; place: lifted grasp with the
part held -> above its drop-off slot), and the other robot in three states over the shared
workspace: at its observation configuration (arm over the table) and at the pre-grasps of two
of its own components (reaching down over the pack). 6 x 2 x 3 = 36 queries; a query whose
start or goal is invalid in its scene is dropped (the count is in the notes).

Every query is planned by both planners with the same seeds, default and GMM alternating so
that both see the same machine load; on the first seed the GMM planner also runs with the
paper's rejection sampler (figures `*_gmm_rejection`, against the default's first-seed runs).
`plan_time` is the whole query as the issue times it: planning (problem, GMM reproduction and
region, OMPL set-up, RRTConnect) plus simplification; the split is reported too, and the
process CPU time beside the wall time (a shared machine's load inflates wall time). Path
length (Cartesian TCP), duration (toppra, limits verified) and their medians are over the
successful runs. The exact clearance re-check is not run here
(the tests do it); the fast scene's lower bound is used.

The group also runs the cluttered query set (`takeapart.bench.clutter`, figures `clutter_*`
from `takeapart.bench.clutter_run`): a 2 x 2 factorial of sampler and goal policy on scenes
where the straight joint path is blocked.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from takeapart.bench import Figure

ALLOCATION = {
    "r1": ("cable_1", "busbar_1", "service_plug_1"),
    "r2": ("leaf_cell_1", "leaf_cell_2", "leaf_cell_3"),
}
WORKING_POSES = {  # the other robot's components whose pre-grasps put its arm over the pack
    "r1": ("busbar_1", "service_plug_1"),
    "r2": ("leaf_cell_2", "leaf_cell_3"),
}


@dataclass(frozen=True, eq=False)
class Query:
    name: str
    robot: str
    target: str
    stage: str
    others: dict
    q_start: np.ndarray
    T_goal: np.ndarray


def benchmark_queries(cell) -> tuple[list[Query], list[str]]:
    """The fixed query set and the names of the dropped queries (with reasons)."""
    from takeapart.planning import goals
    from takeapart.planning.problem import ProblemError, make_problem
    from takeapart.planning.queries import (
        build_scenes,
        pick_goal,
        place_goal,
        start_configuration,
    )
    from takeapart.planning.validity import FastValidity

    queries, dropped = [], []
    for robot, targets in ALLOCATION.items():
        other = next(r for r in cell.robots if r.name != robot)
        q_obs = other.observation if other.observation is not None else other.home
        states = {"obs": q_obs}
        for cid in WORKING_POSES[other.name]:
            q = goals.nearest_goal(other, pick_goal(cell.component(cid)), q_obs)
            if q is not None:
                states[f"at-{cid}"] = q
        for cid in targets:
            comp = cell.component(cid)
            for stage in ("pick", "place"):
                for sname, q_other in states.items():
                    name = f"{robot}-{stage}-{cid}-{other.name}-{sname}"
                    others = {other.name: q_other}
                    scenes = build_scenes(cell, robot, others, target=comp, stage=stage)
                    v = FastValidity(scenes.fast)
                    T = pick_goal(comp) if stage == "pick" else place_goal(cell, comp)
                    try:
                        qs = start_configuration(cell, robot, stage, comp, v)
                        make_problem(cell.robot(robot), v, qs, stage=stage, T_world_goal=T)
                    except ProblemError as exc:
                        dropped.append(f"{name} ({exc.reason})")
                        continue
                    queries.append(Query(name, robot, cid, stage, others, qs, T))
    return queries, dropped


def run_benchmark(quick: bool, seeds: tuple[int, ...] | None = None) -> dict:
    """Both planners on the query set; per planner lists of per-run records."""
    from takeapart.planning.planner import plan_motion
    from takeapart.planning.queries import build_scenes
    from takeapart.world.cell import Cell

    cell = Cell.load()
    queries, dropped = benchmark_queries(cell)
    if quick:
        queries = queries[::3]
    seeds = seeds if seeds is not None else ((1, 2) if quick else (1, 2, 3))
    runs: dict[str, list[dict]] = {"default": [], "gmm": [], "rejection": []}
    # warm-up (numba kernels, model training of the stand-in, OMPL)
    q0 = queries[0]
    for planner in ("default", "gmm"):
        sc = build_scenes(cell, q0.robot, q0.others, target=cell.component(q0.target),
                          stage=q0.stage)  # fmt: skip
        plan_motion(cell, sc, q0.robot, q0.q_start, stage=q0.stage, T_goal=q0.T_goal,
                    planner=planner, seed=0, exact_check=False)  # fmt: skip
    for q in queries:
        comp = cell.component(q.target)
        for seed in seeds:
            order = ["default", "gmm"] if seed % 2 else ["gmm", "default"]
            if seed == seeds[0]:
                order.append("rejection")  # the paper's sampler, on the first seed only
            for variant in order:
                planner = "default" if variant == "default" else "gmm"
                sampler = "rejection" if variant == "rejection" else "efficient"
                sc = build_scenes(cell, q.robot, q.others, target=comp, stage=q.stage)
                res = plan_motion(
                    cell, sc, q.robot, q.q_start, stage=q.stage, T_goal=q.T_goal,
                    planner=planner, sampler=sampler, seed=seed, exact_check=False,
                    time_limit_s=5.0,
                )  # fmt: skip
                m = res.metrics
                runs[variant].append({
                    "query": q.name, "seed": seed, "success": res.success,
                    "reason": res.reason, "planning_s": res.planning_s,
                    "simplify_s": res.simplify_s, "query_s": res.query_s,
                    "query_cpu_s": (res.planning_cpu_s or 0.0) + (res.simplify_cpu_s or 0.0),
                    "path_length_m": None if m is None else m.path_length_m,
                    "joint_length_rad": None if m is None else m.joint_length_rad,
                    "duration_s": None if m is None else m.duration_s,
                    "in_q_simplified": res.in_q_simplified,
                    "left_q": res.simplification_left_q,
                })  # fmt: skip
    return {"queries": [q.name for q in queries], "dropped": dropped, "seeds": seeds,
            "runs": runs}  # fmt: skip


def _median(rows: list[dict], key: str, only_success: bool = True) -> float:
    vals = [r[key] for r in rows if (r["success"] or not only_success) and r[key] is not None]
    return float(np.median(vals)) if vals else float("nan")


def _stage(rows: list[dict], stage: str) -> list[dict]:
    return [r for r in rows if f"-{stage}-" in r["query"]]


def _total(rows: list[dict], other: list[dict], key: str) -> float:
    """Sum of `key` over the (query, seed) pairs that both run lists solved."""
    solved = {(r["query"], r["seed"]) for r in other if r["success"]}
    return float(sum(r[key] for r in rows if r["success"] and (r["query"], r["seed"]) in solved))


def figures(quick: bool) -> list[Figure]:
    from takeapart.bench import clutter_run

    return _fixed_set_figures(quick) + clutter_run.figures(quick)


def _fixed_set_figures(quick: bool) -> list[Figure]:
    data = run_benchmark(quick)
    g, d, rj = data["runs"]["gmm"], data["runs"]["default"], data["runs"]["rejection"]
    d1 = [r for r in d if r["seed"] == data["seeds"][0]]  # the rejection runs' baseline
    n_q, n_s = len(data["queries"]), len(data["seeds"])
    where = f"{n_q} queries x {n_s} seeds, both planners in one run"
    if data["dropped"]:
        where += f"; dropped {len(data['dropped'])}: {', '.join(data['dropped'])}"

    def rate(rows):
        return float(np.mean([r["success"] for r in rows])) if rows else float("nan")

    left = [r["left_q"] for r in g if r["success"] and r["left_q"] is not None]
    in_q = [r["in_q_simplified"] for r in g if r["success"] and r["in_q_simplified"] is not None]
    qg = _median(g, "query_s", only_success=False) * 1e3
    return [
        Figure("plan_time_median_ms_gmm", qg, "ms", "default RRTConnect",
               _median(d, "query_s", only_success=False) * 1e3,
               note=f"planning + simplification, all runs; {where}"),
        Figure("planning_median_ms_gmm", _median(g, "planning_s", False) * 1e3, "ms",
               "default RRTConnect", _median(d, "planning_s", False) * 1e3,
               note="problem + guidance + OMPL set-up + solve"),
        Figure("simplify_median_ms_gmm", _median(g, "simplify_s", False) * 1e3, "ms",
               "default RRTConnect", _median(d, "simplify_s", False) * 1e3,
               note="simplifySolution (MoveIt's default simplification)"),
        Figure("path_length_median_m_gmm", _median(g, "path_length_m"), "m",
               "default RRTConnect", _median(d, "path_length_m"),
               note="Cartesian TCP path length, successful runs; goal ratio <= 0.4"),
        Figure("joint_length_median_rad_gmm", _median(g, "joint_length_rad"), "rad",
               "default RRTConnect", _median(d, "joint_length_rad")),
        Figure("duration_median_s_gmm", _median(g, "duration_s"), "s", "default RRTConnect",
               _median(d, "duration_s"), note="toppra, UR10e limits, 125 Hz"),
        Figure("success_rate_gmm", rate(g), "", None, None, note=where),
        Figure("success_rate_default", rate(d), "", None, None, note=where),
        Figure("query_median_ms_gmm_vs_goal", qg, "ms", "goal: 20 ms", 20.0,
               note="median planning + simplification of the GMM planner"),
        Figure("query_cpu_median_ms_gmm", _median(g, "query_cpu_s", False) * 1e3, "ms",
               "default RRTConnect", _median(d, "query_cpu_s", False) * 1e3,
               note="process CPU time of planning + simplification (less sensitive to a "
               "shared machine's load than wall time)"),
        Figure("path_length_total_m_gmm", _total(g, d, "path_length_m"), "m",
               "default RRTConnect", _total(d, g, "path_length_m"),
               note="sum over the runs both planners solved (the paper's cumulative length)"),
        Figure("path_length_median_m_gmm_place", _median(_stage(g, "place"), "path_length_m"),
               "m", "default RRTConnect", _median(_stage(d, "place"), "path_length_m")),
        Figure("path_length_median_m_gmm_pick", _median(_stage(g, "pick"), "path_length_m"),
               "m", "default RRTConnect", _median(_stage(d, "pick"), "path_length_m")),
        Figure("plan_time_median_ms_gmm_rejection", _median(rj, "query_s", False) * 1e3, "ms",
               "default RRTConnect (same queries, first seed)",
               _median(d1, "query_s", False) * 1e3,
               note="the paper's rejection sampler (uniform q kept when FK(q) in Q)"),
        Figure("path_length_median_m_gmm_rejection", _median(rj, "path_length_m"), "m",
               "default RRTConnect (same queries, first seed)", _median(d1, "path_length_m")),
        Figure("success_rate_gmm_rejection", rate(rj), "", None, None),
        Figure("path_in_q_median_gmm", float(np.median(in_q)) if in_q else float("nan"), "",
               None, None,
               note=f"share of the simplified path's TCP in Q; simplification left Q in "
               f"{sum(left)} of {len(left)} runs"),
    ]  # fmt: skip
