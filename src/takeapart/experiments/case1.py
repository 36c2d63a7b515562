"""Case study I, robot to robot (the paper's Fig. 6 and 7): both robots start from their
observation poses and move at the same time to targets whose paths cross, r1 across to the
service plug on r2's side and r2 across to a module on r1's side.

The reference collision-free trajectory of each robot is its own motion to the same target
with the same planner and seed while the other robot stands still at its start: what it does
undisturbed. The deviation at normalised time s is the TCP distance between the executed and
the reference trajectory at the fraction s of each one's duration, so it measures what the
encounter (avoidance, yielding, replanning) did to the motion, the paper's "path deviations
due to collisions detected whilst motion execution of both robots". It is zero at s = 0 and
at s = 1 when both reach their targets.
"""

from __future__ import annotations

import numpy as np

from takeapart.execution.executor import ReactiveExecutor
from takeapart.execution.replanner import make_planner
from takeapart.experiments.metrics import deviation_profile, tcp_path_length, tcp_positions
from takeapart.planning import goals
from takeapart.planning.learned_goal import store_scorer
from takeapart.planning.queries import pick_goal
from takeapart.sim.runtime import SimRuntime
from takeapart.world.cell import Cell

# robot -> the component above which its crossing target lies
TARGETS = {"r1": "service_plug_1", "r2": "leaf_cell_1"}
MAX_TIME_S = 60.0


def fresh_executor(
    cell: Cell, planner: str, seed: int, count_planning_time: bool = True,
    sampler: str = "efficient",
):  # fmt: skip
    """A simulated cell at the observation poses, with the pack's parts known, and its
    executor (the planning scenes, monitors and the first map)."""
    runtime = SimRuntime(cell)
    for r in cell.robots:
        runtime.sim.set_joint_positions(r.name, r.observation)
    ex = ReactiveExecutor(
        cell, runtime, make_planner(cell, planner, seed, sampler=sampler),
        count_planning_time=count_planning_time,
    )
    ex.set_known_objects([c.as_box() for c in cell.components])
    ex.scan()
    return ex, runtime


def crossing_goals(ex: ReactiveExecutor, cell: Cell, policy: str, seed: int) -> dict:
    """Each robot's joint goal(s) for its crossing target's pose, by the goal policy
    (`loop.default_goal_ik`'s names; the same rule and margin as the loop's, in the
    executor's scene, the goal rng from the seed): (6,) or, for "moveit", (n, 6)."""
    rng = np.random.default_rng([seed, 7])
    out = {}
    for name, cid in TARGETS.items():
        r = cell.robot(name)
        check = goals.SceneCheck(ex.robots[name].fast)
        score = store_scorer(cell, name, "pick") if policy == "learned" else None
        q = goals.goal_configuration(
            policy, r, check, pick_goal(cell.component(cid)), r.observation, rng, score
        )
        if q is None:
            raise RuntimeError(f"case 1: no IK for {name}'s target above {cid}")
        out[name] = q
    return out


def _execute(cell, planner, seed, moving, policy, count_planning_time, sampler):
    ex, runtime = fresh_executor(cell, planner, seed, count_planning_time, sampler)
    try:
        targets = crossing_goals(ex, cell, policy, seed)  # the same in every run of a seed
        recs = {}
        for n in moving:
            q = targets[n]
            states = q if q.ndim == 2 else None
            recs[n] = ex.move(n, q if states is None else q[0], f"case1 {n}", goal_states=states)
        ex.run(max_time=MAX_TIME_S)
        return recs, ex
    finally:
        runtime.close()


def run_trial(
    cell: Cell, planner: str, seed: int, count_planning_time: bool = True,
    goal_ik: str = "auto", sampler: str = "efficient",
) -> dict:  # fmt: skip
    """One trial; `goal_ik` as the loop's (`auto`: `loop.default_goal_ik(planner)`)."""
    from takeapart.loop import default_goal_ik

    policy = default_goal_ik(planner) if goal_ik == "auto" else goal_ik
    names = [n for n in TARGETS if n in {r.name for r in cell.robots}]
    refs = {}
    for n in names:
        recs, _ = _execute(cell, planner, seed, [n], policy, count_planning_time, sampler)
        refs[n] = recs[n]
    recs, ex = _execute(cell, planner, seed, names, policy, count_planning_time, sampler)
    out: dict = {"failed": []}
    profiles = {}
    t_end = 0.0
    for n in names:
        r, m, ref = cell.robot(n), recs[n], refs[n]
        if m.status != "done":
            out["failed"].append({"id": n, "reason": m.reason or m.status})
        if ref.status != "done":
            out["failed"].append({"id": f"{n} reference", "reason": ref.reason or ref.status})
        t_end = max(t_end, m.t_end if m.t_end is not None else ex.t)
        out[f"{n}_path_length_m"] = tcp_path_length(r, m.q_path)
        if m.q_path and ref.q_path:
            dev = deviation_profile(
                np.asarray(m.t_path),
                tcp_positions(r, m.q_path),
                np.asarray(ref.t_path),
                tcp_positions(r, ref.q_path),
            )
            profiles[n] = dev.tolist()
            out[f"{n}_peak_deviation_m"] = float(dev.max())
        else:
            out[f"{n}_peak_deviation_m"] = None
    out.update(
        {
            "goal_policy": policy,
            "time_s": t_end,
            "replans": int(sum(m.replans for m in recs.values())),
            "near_collisions": int(sum(m.near_collisions for m in recs.values())),
            "collisions": len(ex.runtime.real_contacts),
            "min_separation_m": float(ex.runtime.min_separation),
            "planning_wall_s": float(sum(m.planning_wall_s for m in recs.values())),
            "profiles": {"deviation": profiles},
        }
    )
    return out
