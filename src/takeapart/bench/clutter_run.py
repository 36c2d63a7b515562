"""The clutter figures of `takeapart bench --only planning`: a 2 x 2 factorial on the
cluttered queries (`takeapart.bench.clutter`), plus our joint-interpolation variant.

Factors: the sampler, uniform (`default`) or Algorithm 1's GMM-informed region sampler
(`gmm`: samples, edges and shortcuts in Q, `planning.q_constraint`), and the goal policy,
MoveIt's goal states (`moveit`: every valid IK branch a goal-tree root, in a seeded random
order) or the learned branch (`learned`: the branch the model's demonstrations ended on,
`planning.learned_goal`, one goal state; the nearest valid branch where that one is not
valid). The fifth cell is the `EfficientSampler` (joint-interpolation prior) with the learned
branch, `efficient_learned`.
Every cell plans every query with the same seed and the same time limit (`TIME_LIMIT_S`
for RRTConnect, `SIMPLIFY_S` for the simplification); the cells alternate per query so that
all see the same machine load.

Figures, for each cell c (`<c>` = `default_moveit`, `gmm_moveit`, `default_learned`,
`gmm_learned`, `efficient_learned`): `clutter_success_rate_<c>`,
`clutter_plan_time_median_ms_<c>` (planning + simplification, all runs: a failure counts its
time), `clutter_path_length_median_m_<c>` (TCP path, successful runs), each against the
uniform sampler under the same goal policy. The headline names of the issue are the GMM and
the MoveIt-like default under the same goal policy (MoveIt's goal states):
`clutter_success_rate_gmm`, `clutter_success_rate_default`,
`clutter_path_length_median_m_gmm`, `clutter_plan_time_median_ms_gmm` (ratios against the
default) and `clutter_path_in_q_median_gmm` (share of the simplified path's TCP in Q).
`clutter_success_rate_gmm_<kind>` splits the GMM's success by query kind.
"""

from __future__ import annotations

import numpy as np

from takeapart.bench import Figure

TIME_LIMIT_S = 3.0
SIMPLIFY_S = 1.0
QUICK_N = 50
CELLS = {  # name: (planner, sampler, goal policy)
    "default_moveit": ("default", "efficient", "moveit"),
    "gmm_moveit": ("gmm", "region", "moveit"),
    "default_learned": ("default", "efficient", "learned"),
    "gmm_learned": ("gmm", "region", "learned"),
    "efficient_learned": ("gmm", "efficient", "learned"),
}


def run(quick: bool, seed: int = 1) -> dict:
    """Every cell on every query; per cell a list of per-run records."""
    from takeapart.bench.clutter import load_queries, quick_subset, scenes_for
    from takeapart.planning.planner import plan_motion
    from takeapart.world.cell import Cell

    cell = Cell.load()
    queries = load_queries()
    if quick:
        queries = quick_subset(queries, QUICK_N)
    runs: dict[str, list[dict]] = {c: [] for c in CELLS}
    names = list(CELLS)
    q0 = queries[0]
    for c in ("default_moveit", "gmm_moveit"):  # warm-up (numba kernels, the stand-in model)
        p, smp, g = CELLS[c]
        plan_motion(cell, scenes_for(cell, q0), q0.robot, q0.q_start, stage=q0.stage,
                    T_goal=q0.T_goal, planner=p, sampler=smp, goal_policy=g, seed=0,
                    exact_check=False, time_parameterise_path=False)  # fmt: skip
    for i, q in enumerate(queries):
        order = names[i % len(names):] + names[: i % len(names)]
        for c in order:
            p, smp, g = CELLS[c]
            res = plan_motion(
                cell, scenes_for(cell, q), q.robot, q.q_start, stage=q.stage, T_goal=q.T_goal,
                planner=p, sampler=smp, goal_policy=g, seed=seed + i, exact_check=False,
                time_limit_s=TIME_LIMIT_S, simplify_time_s=SIMPLIFY_S,
                time_parameterise_path=False,
            )  # fmt: skip
            m = res.metrics
            runs[c].append({
                "query": q.name, "kind": q.kind, "success": res.success, "reason": res.reason,
                "query_s": res.query_s,
                "path_length_m": None if m is None else m.path_length_m,
                "in_q_simplified": res.in_q_simplified,
                "q_relaxed": res.stats.get("q_relaxed"),
                "in_q_constraint": res.stats.get("in_q_constraint"),
            })  # fmt: skip
    return {"queries": [q.name for q in queries], "runs": runs}


def _med(rows: list[dict], key: str, only_success: bool = True) -> float:
    v = [r[key] for r in rows if (r["success"] or not only_success) and r[key] is not None]
    return float(np.median(v)) if v else float("nan")


def _rate(rows: list[dict]) -> float:
    return float(np.mean([r["success"] for r in rows])) if rows else float("nan")


def figures(quick: bool) -> list[Figure]:
    from takeapart.bench.clutter import KINDS

    data = run(quick)
    R = data["runs"]
    n = len(data["queries"])
    where = f"{n} cluttered queries (straight joint path blocked, reference-solved), seed 1"
    out: list[Figure] = []
    g, d = R["gmm_moveit"], R["default_moveit"]
    in_q = [r["in_q_simplified"] for r in g if r["success"] and r["in_q_simplified"] is not None]
    relaxed = sum(bool(r["q_relaxed"]) for r in g)
    in_qc = [r["in_q_constraint"] for r in g if r["success"] and r["in_q_constraint"] is not None]
    out += [
        Figure("clutter_success_rate_gmm", _rate(g), "", None, None,
               note=f"Algorithm 1 (region sampler, path in Q) + MoveIt goal states; {where}"),
        Figure("clutter_success_rate_default", _rate(d), "", None, None,
               note=f"uniform RRTConnect + MoveIt goal states; {where}"),
        Figure("clutter_path_length_median_m_gmm", _med(g, "path_length_m"), "m",
               "MoveIt-like default (same goal policy)", _med(d, "path_length_m"),
               note="TCP path, successful runs; issue target ratio <= 0.6"),
        Figure("clutter_plan_time_median_ms_gmm", _med(g, "query_s", False) * 1e3, "ms",
               "MoveIt-like default (same goal policy)", _med(d, "query_s", False) * 1e3,
               note=f"planning + simplification, all runs (limit {TIME_LIMIT_S} s); "
               "issue target ratio <= 1.0"),
        Figure("clutter_path_in_q_median_gmm", float(np.median(in_q)) if in_q else float("nan"),
               "", None, None,
               note=f"share of the simplified TCP path in Q; the search in Q' was relaxed in "
               f"{relaxed} of {len(g)} runs; issue target >= 0.8"),
        Figure("clutter_path_in_q_constraint_median_gmm",
               float(np.median(in_qc)) if in_qc else float("nan"), "", None, None,
               note="share of the simplified TCP path in Q' = Q + the GMR tube + entry balls "
               "(the set the planner keeps the path in)"),
    ]  # fmt: skip
    for c, rows in R.items():
        goal = CELLS[c][2]
        base = R[f"default_{goal}"]
        bname = f"uniform sampler, {goal} goal" if c != f"default_{goal}" else None
        out += [
            Figure(f"clutter_success_rate_{c}", _rate(rows), "", None, None),
            Figure(f"clutter_path_length_median_m_{c}", _med(rows, "path_length_m"), "m",
                   bname, _med(base, "path_length_m") if bname else None),
            Figure(f"clutter_plan_time_median_ms_{c}", _med(rows, "query_s", False) * 1e3, "ms",
                   bname, _med(base, "query_s", False) * 1e3 if bname else None),
        ]  # fmt: skip
    # the goal factor alone: the learned branch against MoveIt's goal states, uniform sampler
    out.append(Figure(
        "clutter_path_length_median_m_goal_learned_vs_moveit",
        _med(R["default_learned"], "path_length_m"), "m", "uniform sampler, MoveIt goal states",
        _med(d, "path_length_m"), note="the goal policy's effect with the sampler fixed",
    ))  # fmt: skip
    for k in KINDS:
        rows = [r for r in g if r["kind"] == k]
        if rows:
            out.append(Figure(f"clutter_success_rate_gmm_{k}", _rate(rows), "", None, None,
                              note=f"{len(rows)} queries; default: "
                              f"{_rate([r for r in d if r['kind'] == k]):.3f}"))  # fmt: skip
    return out
