"""The cell's self-checks (`takeapart cell`): does the built cell hang together?

Where the simulated world and the planner's models meet, so it lives beside `loop.py`, not in
either layer. Each check is a name, a verdict and a sentence that says what was measured.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from takeapart.grasping import top_down_grasp  # re-exported: loop.py imports it from here
from takeapart.planning.scene import PlanningScene
from takeapart.robots.urdf import TCP_LINK
from takeapart.world.cell import Cell
from takeapart.world.sim import Frame, SimulatedCell
from takeapart.world.transforms import pose


@dataclass(frozen=True)
class Check:
    name: str
    passed: bool
    detail: str


def run_checks(cell: Cell, sim: SimulatedCell, frames: dict[str, Frame]) -> list[Check]:
    checks: list[Check] = []

    # the planner's FK (Pinocchio) and the simulator's (PyBullet) read the same URDF frames
    worst = 0.0
    for r in cell.robots:
        for q in (r.home, r.observation if r.observation is not None else r.home):
            sim.set_joint_positions(r.name, q)
            worst = max(
                worst, float(np.abs(sim.link_pose(r.name, TCP_LINK) - r.kinematics.fk(q)).max())
            )
    checks.append(
        Check("fk_matches_simulator", worst < 1e-6, f"max TCP pose difference {worst:.2e}")
    )

    # home and observation configurations are free in the planning scene and the simulator
    for label, attr in (("home", "home"), ("observation", "observation")):
        ok, worst_d, detail = True, np.inf, []
        for r in cell.robots:
            q = getattr(r, attr)
            if q is None:
                continue
            sim.set_joint_positions(r.name, q)
        for r in cell.robots:
            q = getattr(r, attr)
            if q is None:
                continue
            scene = PlanningScene(cell, r.name)
            for other in cell.robots:
                if other.name != r.name and getattr(other, attr) is not None:
                    scene.set_joint_state(other.name, getattr(other, attr))
            d = scene.distances(q)
            worst_d = min(worst_d, d.d_total)
            if d.d_total <= 0:
                ok = False
                detail.append(f"{d.nearest.a} touches {d.nearest.b}")
        real = sim.collisions()
        if real:
            ok = False
            detail.append(f"simulator contact {real[0].a}-{real[0].b}")
        checks.append(
            Check(
                f"{label}_configurations_collision_free",
                ok,
                "; ".join(detail) or f"min d_total {worst_d:.3f} m, no contact in the simulator",
            )
        )

    # the exact scene's robot-robot distance agrees with the simulator's
    if len(cell.robots) >= 2:
        a, b = cell.robots[0], cell.robots[1]
        scene = PlanningScene(cell, a.name)
        scene.set_joint_state(b.name, b.observation if b.observation is not None else b.home)
        qa = a.observation if a.observation is not None else a.home
        sim.set_joint_positions(a.name, qa)
        sim.set_joint_positions(b.name, b.observation if b.observation is not None else b.home)
        d_scene = scene.distances(qa).d_robot
        d_sim = sim.min_distance_between_robots(a.name, b.name)
        checks.append(
            Check(
                "replica_distance_matches_simulator",
                abs(d_scene - d_sim) < 2e-3,
                f"planning scene {d_scene:.4f} m, simulator {d_sim:.4f} m",
            )
        )

    # every enabled component can be grasped from above by at least one robot
    unreachable = []
    for c in cell.components:
        T = top_down_grasp(c.T_world_part, c.size)
        if not any(r.ik.solve_nearest(T, r.home) is not None for r in cell.robots):
            unreachable.append(c.id)
    checks.append(
        Check(
            "components_reachable",
            not unreachable,
            f"unreachable: {', '.join(unreachable)}" if unreachable else "every component has IK",
        )
    )
    bad_drop = []
    for label, d in cell.dropoffs.items():
        T = pose(d.center + np.array([0, 0, 0.05]), (np.pi, 0.0, 0.0))
        if not any(r.ik.solve_nearest(T, r.home) is not None for r in cell.robots):
            bad_drop.append(label)
    checks.append(
        Check(
            "dropoffs_reachable",
            not bad_drop,
            f"unreachable: {', '.join(bad_drop)}" if bad_drop else "every drop-off has IK",
        )
    )

    # the eye-in-hand cameras at their observation poses see every component
    seen: set[str] = set()
    for r in cell.robots:
        if r.camera is None or r.camera.name not in frames:
            continue
        f = frames[r.camera.name]
        ids, counts = np.unique(f.segmentation[f.segmentation >= 0], return_counts=True)
        seen |= {f.labels[i] for i, n in zip(ids, counts, strict=True) if n >= 20}
    missing = [c.id for c in cell.components if c.id not in seen]
    checks.append(
        Check(
            "observation_cameras_see_every_component",
            not missing,
            f"not seen: {', '.join(missing)}" if missing else "all components in view",
        )
    )
    for cam in cell.cameras:
        f = frames.get(cam.name)
        if f is None:
            continue
        ids = set(np.unique(f.segmentation[f.segmentation >= 0]).tolist())
        seen_robots = {f.labels[i] for i in ids} & {r.name for r in cell.robots}
        missing_r = sorted({r.name for r in cell.robots} - seen_robots)
        checks.append(
            Check(
                f"{cam.name}_sees_every_robot",
                not missing_r,
                f"not seen: {', '.join(missing_r)}" if missing_r else "all robots in view",
            )
        )
    return checks
