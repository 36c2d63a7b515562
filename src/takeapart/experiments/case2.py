"""Case study II, a moving obstacle (the paper's Fig. 8 and 9): an object fixed to robot 1's
tool moves at random through the workspace while robot 2 picks a module, carries it and
places it at the drop-off.

- r1 drives a chain of random motions (TCP targets drawn uniformly in a box over the pack
  and the path to the modules' drop-off, the tool pointing down), planned and monitored like
  any motion. The object on its tool is real in the simulated world and unknown to the
  robots' software: r2 sees it only through the fixed depth camera, in the occupancy map.
  r1 itself is known to r2 as usual (its joint states drive r2's replica). r1 is blind to the
  map, since the only thing the map holds near it is the object on its own tool.
- An *experiment* fixes r1's random script and which module r2 moves (`experiment` seeds its
  generator, so all repeats and both planners meet the same disturbance); a *repeat* varies
  the planners' seed. The paper: five experiments, each repeated five times.
- Metrics of r2's task: end-to-end time (planning and execution, from task start to the end
  of the return to the observation pose), the TCP path length, and the condition number of
  J J^T along the executed trajectory (its peak, mean, and the profile over normalised time).
"""

from __future__ import annotations

import numpy as np

from takeapart.experiments.metrics import condition_numbers, resample
from takeapart.loop import DisassemblyLoop
from takeapart.world.cell import Box, Cell

OBJECT_SIZE = np.array([0.10, 0.10, 0.10])
# r1's random TCP targets: over the pack's middle and the path to the modules' drop-off
RANDOM_BOX = (np.array([-0.35, -0.45, 0.38]), np.array([0.30, 0.25, 0.75]))
# the object hangs this far below the TCP (on a rod), clear of the camera's robot filter, so
# that the camera sees all of it
OBJECT_GAP_M = 0.08
MIN_GAP_TO_OTHERS_M = 0.30  # a random target keeps this far from the other robots' TCPs
MODULES = ("leaf_cell_1", "leaf_cell_2", "leaf_cell_3")


class RandomMotions:
    """A step hook that keeps `robot` moving: whenever it is idle, it plans a motion to the
    next random TCP target of its own generator (targets without an IK solution are
    skipped)."""

    def __init__(self, loop: DisassemblyLoop, robot: str, rng: np.random.Generator):
        self.loop, self.robot, self.rng = loop, robot, rng
        r = loop.cell.robot(robot)
        self.R = r.kinematics.fk(r.observation)[:3, :3]
        self.moves = 0
        self.active = True

    def __call__(self, ex) -> None:
        if not self.active or ex.busy(self.robot):
            return
        r = self.loop.cell.robot(self.robot)
        q_now = ex.robots[self.robot].controller.q
        for _ in range(20):
            T = np.eye(4)
            T[:3, :3] = self.R
            T[:3, 3] = self.rng.uniform(*RANDOM_BOX)
            others = [
                self.loop.cell.robot(n).kinematics.fk(o.controller.q)[:3, 3]
                for n, o in ex.robots.items()
                if n != self.robot
            ]
            if any(np.linalg.norm(T[:3, 3] - p) < MIN_GAP_TO_OTHERS_M for p in others):
                continue
            q = r.ik.solve_nearest(T, q_now)
            if q is None or np.max(np.abs(q - q_now)) > 2.5:
                continue
            d = ex.robots[self.robot].fast.distances_batch(q)
            if min(d.d_env[0], d.d_robot[0]) > 0.05 and d.d_self[0] > 0.01:
                ex.move(self.robot, q, f"random {self.moves}", stage="pick")
                self.moves += 1
                return


def run_trial(
    cell: Cell,
    planner: str,
    experiment: int,
    repeat: int,
    seed: int,
    count_planning_time: bool = True,
    goal_ik: str = "auto",
    sampler: str = "efficient",
) -> dict:
    loop = DisassemblyLoop(
        cell, planner, seed, count_planning_time=count_planning_time, record=False,
        goal_ik=goal_ik, sampler=sampler,
    )  # fmt: skip
    try:
        ex = loop.ex
        ex.map_blind = frozenset({"r1"})
        ex.scan()
        loop.scan()
        # the disturbance: a box fixed under r1's TCP, real in the world, in r1's own scenes
        T_tcp = loop.runtime.sim.link_pose("r1", "tcp")
        T_obj = T_tcp.copy()
        T_obj[:3, 3] += T_tcp[:3, 2] * (OBJECT_SIZE[2] / 2 + OBJECT_GAP_M)  # along the tool axis
        box = Box("moving_object", T_obj, OBJECT_SIZE, (0.85, 0.15, 0.15, 1.0))
        loop.runtime.sim.add_obstacle(box)
        loop.runtime.sim.attach(box.name, "r1", known=False)
        T_tcp_obj = np.linalg.inv(T_tcp) @ T_obj
        rt1 = ex.robots["r1"]
        rt1.fast.attach(box.name, OBJECT_SIZE, T_tcp_obj)
        rt1.exact.attach(box.name, OBJECT_SIZE, T_tcp_obj)
        rng = np.random.default_rng([2, experiment])
        target = MODULES[int(rng.integers(len(MODULES)))]
        driver = RandomMotions(loop, "r1", rng)
        ex.step_hooks.append(driver)
        # r1 gets going before r2 starts
        ex.run(until=lambda: driver.moves > 0 and ex.t > 1.0, max_time=5.0)
        rec = loop.do_task(target, "r2")
        driver.active = False
        t, q = [], []
        for m in rec.motions:
            t.extend(m.t_path)
            q.extend(m.q_path)
        r2 = cell.robot("r2")
        cond = condition_numbers(r2, np.asarray(q)) if q else np.zeros(0)
        profile = resample(np.asarray(t), cond[:, None])[:, 0] if len(t) else None
        return {
            "experiment": experiment,
            "repeat": repeat,
            "goal_policy": loop.goal_ik,
            "target": target,
            "time_s": None if rec.t_end is None else rec.t_end - rec.t_start,
            "path_length_m": rec.path_length_m,
            "condition_peak": float(cond.max()) if len(cond) else None,
            "condition_mean": float(cond.mean()) if len(cond) else None,
            "replans": rec.replans,
            "near_collisions": rec.near_collisions,
            "collisions": len(ex.runtime.real_contacts),
            "min_separation_m": float(ex.runtime.min_separation),
            "disturbance_moves": driver.moves,
            "planning_wall_s": float(sum(m.planning_wall_s for m in rec.motions)),
            "failed": [] if rec.status == "done" else [{"id": target, "reason": rec.reason}],
            "profiles": {"condition": None if profile is None else profile.tolist()},
        }
    finally:
        loop.close()
