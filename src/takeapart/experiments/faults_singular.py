"""The singularity faults of `takeapart stress --faults` (issue 18), the world's doing like the
others (`experiments.faults`): injected through the simulated runtime, never through the loop.

- `singular-start`: when the k-th task (k among the first three) starts its first motion (to
  its pre-grasp), while the arm still stands (the plan's time), the world moves it
  (`SimRuntime.displace`: a hand-guided move) to within 1 to 4 degrees of its wrist
  (sin q5 = 0) or elbow (sin q3 = 0) singularity, drawn from the seed, the other kind if the
  first is not clear (a state at least 5 cm from everything, and from the other arms along
  their planned paths). The task starts there: the loop learns of it only from the joint
  states (the executor takes them and replans from there). Where planning takes no
  simulated time (`--reproducible`) the arm sets off at once and the next task is tried.
  The shoulder singularity is not drawn (no closed form for "a few degrees" from it).
- `deadlock`: 0.05 to 0.6 s into the k-th carry's transfer, a 10 cm box comes at the
  carrying arm's tool from the side opposite to the tool direction that drives the arm
  fastest towards a singularity (u = the linear part of J^-T d log cond / dq), in 2.5 s
  from 0.45 m to 0.16 m from where the tool was (plus half the held part's diagonal and
  5 cm), stays 2 to 6 s and leaves upwards: the avoidance flees along u, towards the
  singularity. Where it can, the world also puts the other (idle) robot in the way (its
  tool, pointing down, 0.35-0.55 m along u beyond the carrying tool, at least 15 cm from
  the carrying arm along its path): the other robot blocks the way out.
"""

from __future__ import annotations

import numpy as np

SINGULAR_DEG = (1.0, 4.0)
SINGULAR_KINDS = ("wrist", "elbow")
PUSH_S = (2.0, 6.0)
PUSH_FROM_M, PUSH_TO_M = 0.45, 0.16
PUSH_CLEAR_M = 0.10  # the box's way keeps this from every link (the tool's excepted)
PUSH_APPROACH_S = 2.5  # the box's approach (0.12 m/s on average: the map sees it coming)
BLOCK_AT_M = (0.35, 0.45, 0.55)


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


def put_near_singular(loop, plan, robot: str) -> str | None:
    """singular-start: the world moves `robot`, standing, near a singularity; its detail or
    None (nothing clear)."""
    from takeapart.robots.singularity import SingularityMeasure

    sim = loop.runtime.sim
    q_now = sim.joint_positions(robot)
    kinds = [plan.kind] + [k for k in SINGULAR_KINDS if k != plan.kind]
    others = [r.name for r in loop.cell.robots if r.name != robot]
    for kind in kinds:
        q = near_singular(q_now, kind, plan.degrees)
        if not all(_clear_of(loop, robot, q, o, 0.05) for o in others):
            continue
        loop.runtime.displace(robot, q)
        cond = float(SingularityMeasure.of(loop.cell.robot(robot)).condition_numbers(q)[0])
        return f"{robot} put {plan.degrees:.1f} deg from its {kind} singularity (cond {cond:.0f})"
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
    held = loop.ex.held(robot)  # what it carries: the box stops clear of that too
    reach = 0.0 if held is None else 0.5 * float(np.linalg.norm(held[1])) + 0.05
    start = p - (PUSH_FROM_M + reach) * u
    stop = p - (PUSH_TO_M + reach) * u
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
    a = PUSH_APPROACH_S
    times = np.array([t, t + a, t + a + plan.duration_s, t + a + 2.0 + plan.duration_s])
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
        if _block(loop, other, robot, p, u, reach):
            detail += f"; {other} put in the way"
            break
    else:
        detail += "; no other robot could be put in the way"
    return detail


def _block(loop, other: str, robot: str, p: np.ndarray, u: np.ndarray, reach: float) -> bool:
    """Put `other` (idle) with its tool down along u beyond `robot`'s tool, 15 cm clear of
    `robot` along its path; whether it could be."""
    from takeapart.world.transforms import pose

    sim = loop.runtime.sim
    ro = loop.cell.robot(other)
    for dist in BLOCK_AT_M:
        for up in (0.0, 0.1):
            T = pose(tuple(p + (dist + reach) * u + [0.0, 0.0, up]), (np.pi, 0.0, 0.0))
            qo = ro.ik.solve_nearest(T, sim.joint_positions(other))
            if qo is not None and _clear_of(loop, other, qo, robot, 0.15):
                loop.runtime.displace(other, qo)
                return True
    return False
