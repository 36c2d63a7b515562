"""The singularity faults of `takeapart stress --faults` (issue 18), the world's doing like the
others (`experiments.faults`): injected through the simulated runtime, never through the loop.

- `singular-start`: when the k-th carry starts (k among the first three), the other robot,
  standing idle, is moved by the world (`SimRuntime.displace`: a hand-guided move while the
  loop leaves it idle) to within 1 to 4 degrees of its wrist (sin q5 = 0) or elbow
  (sin q3 = 0) singularity, drawn from the seed, the other kind if the first is not clear
  (a state at least 5 cm from everything, and from the carrying arm along its planned
  path). Its next task starts there: the loop learns of it only from the joint states.
  The shoulder singularity is not drawn (no closed form for "a few degrees" from it).
- `deadlock`: 0.05 to 0.6 s into the k-th carry's transfer, a 10 cm box comes at the
  carrying arm's tool from the side opposite to the tool direction that drives the arm
  fastest towards a singularity (u = the linear part of J^-T d log cond / dq), stops 16 cm
  from where the tool was, stays 2 to 6 s and leaves upwards: the avoidance flees along u,
  towards the singularity. Where it can, the world also puts the other (idle) robot in the
  way (its tool, pointing down, 0.45 m along u from the carrying tool, at least 15 cm from
  the carrying arm): the other robot blocks the way out.
"""

from __future__ import annotations

import numpy as np

SINGULAR_DEG = (1.0, 4.0)
SINGULAR_KINDS = ("wrist", "elbow")
PUSH_S = (2.0, 6.0)
PUSH_FROM_M, PUSH_TO_M = 0.45, 0.16
PUSH_CLEAR_M = 0.10  # the box's way keeps this from every link (the tool's excepted)
BLOCK_AT_M = 0.45


def draw(plan, rng: np.random.Generator, n_parts: int) -> None:
    """Fill the plan of a singularity fault from its generator."""
    plan.carry = int(rng.integers(0, max(1, min(3, n_parts))))
    plan.delay_s = float(rng.uniform(0.05, 0.6))
    if plan.name == "singular-start":
        plan.kind = SINGULAR_KINDS[int(rng.integers(len(SINGULAR_KINDS)))]
        plan.degrees = float(rng.uniform(*SINGULAR_DEG))
    else:
        plan.duration_s = float(rng.uniform(*PUSH_S))


def near_singular(q: np.ndarray, kind: str, degrees: float) -> np.ndarray:
    """q with its wrist (q5) or elbow (q3) joint `degrees` from the nearest multiple of pi,
    on the side it is on now."""
    q = np.asarray(q, dtype=float).copy()
    j = 4 if kind == "wrist" else 2
    base = np.round(q[j] / np.pi) * np.pi
    side = np.sign(q[j] - base) or 1.0
    q[j] = base + side * np.radians(degrees)
    return q


def _others_path(loop, robot: str) -> np.ndarray:
    """Where `robot` is and is going to be (its current motion's planned path), (N, 6)."""
    rt = loop.ex.robots[robot]
    Q = [rt.controller.q]
    m = rt.motion
    if m is not None and m.status == "running" and m.planned_paths:
        Q.extend(np.asarray(m.planned_paths[-1]))
    return np.asarray(Q)


def _clear_of(loop, robot: str, q: np.ndarray, other: str, margin: float) -> bool:
    """Whether `robot` at q keeps `margin` from the cell and from `other` along its path."""
    from takeapart.planning.sphere_scene import SphereScene

    sc = SphereScene(loop.cell, robot)
    for b in loop.cell.components:
        sc.add_box(b.as_box())
    held = loop.ex.held(other)
    if held is not None:  # what the other arm carries
        sc.set_replica_attachment(other, *held)
    for qo in _others_path(loop, other):
        sc.set_joint_state(other, qo)
        d = sc.distances_batch(q)
        if min(float(d.d_env[0]), float(d.d_robot[0])) < margin:
            return False
    return True


def put_near_singular(loop, plan, robot: str, carrier: str) -> str | None:
    """singular-start: the world moves idle `robot` near a singularity; its detail or None."""
    from takeapart.robots.singularity import SingularityMeasure

    sim = loop.runtime.sim
    q_now = sim.joint_positions(robot)
    kinds = [plan.kind] + [k for k in SINGULAR_KINDS if k != plan.kind]
    for kind in kinds:
        q = near_singular(q_now, kind, plan.degrees)
        if not _clear_of(loop, robot, q, carrier, 0.05):
            continue
        loop.runtime.displace(robot, q)
        cond = float(SingularityMeasure.of(loop.cell.robot(robot)).condition_numbers(q)[0])
        return (
            f"{robot} put {plan.degrees:.1f} deg from its {kind} singularity "
            f"(cond {cond:.0f}) while {carrier} carries"
        )
    return None


def push_direction(robot, q: np.ndarray) -> np.ndarray | None:
    """The unit tool direction (orientation held) that raises log cond fastest."""
    from takeapart.robots.singularity import SingularityMeasure

    m = SingularityMeasure.of(robot)
    _, g = m.log_condition_gradient(q)
    J = robot.kinematics.jacobian(q)
    try:
        u = np.linalg.solve(J.T, g)[:3]
    except np.linalg.LinAlgError:
        return None
    n = float(np.linalg.norm(u))
    return u / n if n > 1e-9 else None


def push_towards_singularity(loop, plan, robot: str) -> str | None:
    """deadlock: a box comes at `robot`'s tool from the side opposite u, and the other robot
    is put in the way along u where it can; the detail, or None (tried again next cycle)."""
    from takeapart.robots.ur_params import LINK_NAMES
    from takeapart.world.cell import Box
    from takeapart.world.obstacles import ScriptedObstacle
    from takeapart.world.transforms import pose

    sim = loop.runtime.sim
    r = loop.cell.robot(robot)
    q = sim.joint_positions(robot)
    u = push_direction(r, q)
    if u is None:
        return None
    p = sim.link_pose(robot, "tcp")[:3, 3]
    start, stop = p - PUSH_FROM_M * u, p - PUSH_TO_M * u
    if start[2] < 0.1 or stop[2] < 0.1:
        return None  # it would come through the table or the pack
    links = np.array([
        sim.link_pose(c.name, n)[:3, 3]
        for c in loop.cell.robots for n in LINK_NAMES
        if not (c.name == robot and n in LINK_NAMES[-2:])
    ])  # fmt: skip
    way = start + np.linspace(0.0, 1.0, 8)[:, None] * (stop - start)
    if np.min(np.linalg.norm(way[:, None] - links[None], axis=2)) < PUSH_CLEAR_M + 0.05:
        return None
    t = loop.runtime.t
    times = np.array([t, t + 1.2, t + 1.2 + plan.duration_s, t + 3.2 + plan.duration_s])
    box = Box("pusher", pose(start), np.array([0.10, 0.10, 0.10]), (0.6, 0.2, 0.8, 1.0))
    gone = stop + [0.0, 0.0, 3.0]
    loop.runtime.add_obstacle(ScriptedObstacle(box, times, np.array([start, stop, stop, gone])))
    detail = f"a box pushes {robot}'s tool along ({u[0]:.2f}, {u[1]:.2f}, {u[2]:.2f}) " \
             f"for {plan.duration_s:.1f} s"  # fmt: skip
    others = [
        c.name for c in loop.cell.robots
        if c.name != robot and (loop.ex.robots[c.name].motion is None
                                or loop.ex.robots[c.name].motion.status != "running")
    ]  # fmt: skip
    for other in others:
        ro = loop.cell.robot(other)
        T = pose(tuple(p + BLOCK_AT_M * u), (np.pi, 0.0, 0.0))
        qo = ro.ik.solve_nearest(T, sim.joint_positions(other))
        if qo is not None and _clear_of(loop, other, qo, robot, 0.15):
            loop.runtime.displace(other, qo)
            detail += f"; {other} put in the way"
            break
    else:
        detail += "; no other robot could be put in the way"
    return detail
