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
  tool, pointing down, 0.25 m beside a point 50-80 % along the carrier's planned route, else
  0.35-0.55 m along u beyond the carrying tool; 15 cm from the carrying arm as it stands,
  3 cm from its route): the other robot blocks the way on, until 2 s after the box has
  gone, when the world moves it back where it stood (once that is clear, and only while the
  loop has given it no task meanwhile).
"""

from __future__ import annotations

import numpy as np

SINGULAR_DEG = (1.0, 4.0)
SINGULAR_KINDS = ("wrist", "elbow")
PUSH_S = (2.0, 6.0)
PUSH_FROM_M, PUSH_TO_M = 0.45, 0.16
PUSH_CLEAR_M = 0.20  # the box's way keeps this from every arm (the pushed wrist excepted)
PUSH_APPROACH_S = 2.5  # the box's approach (0.12 m/s on average: the map sees it coming)
BLOCK_AT_M = (0.35, 0.45, 0.55)
BLOCK_SIDE_M = 0.25  # beside the carrier's route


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


def _clear_of(
    loop, robot: str, q: np.ndarray, other: str, margin: float, path: bool = True
) -> bool:
    """Whether `robot` at q keeps `margin` from `other` where it stands and (`path`) along
    its planned path, and min(margin, 5 cm) from the cell."""
    from takeapart.planning.sphere_scene import SphereScene

    sc = SphereScene(loop.cell, robot)
    for b in loop.cell.components:
        sc.add_box(b.as_box())
    held = loop.ex.held(other)
    if held is not None:  # what the other arm carries
        sc.set_replica_attachment(other, *held)
    for qo in _others_path(loop, other)[: None if path else 1]:
        sc.set_joint_state(other, qo)
        d = sc.distances_batch(q)
        if float(d.d_env[0]) < min(margin, 0.05) or float(d.d_robot[0]) < margin:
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


def _arm_points(sim, name: str, upto: int) -> np.ndarray:
    """Points along an arm's chain of link origins (10 a segment), links 0..upto."""
    from takeapart.robots.ur_params import LINK_NAMES

    o = np.array([sim.link_pose(name, n)[:3, 3] for n in LINK_NAMES[: upto + 1]])
    s = np.linspace(0.0, 1.0, 10)[:, None]
    return np.vstack([a + s * (b - a) for a, b in zip(o[:-1], o[1:], strict=True)])


def _min_gap(loop, robot: str, start: np.ndarray, stop: np.ndarray) -> float:
    """The box's way against every arm's chain (the pushed arm's up to its wrist 1: the box
    comes at its wrist and tool, not at its upper arm or forearm), minus the box's half
    diagonal."""
    sim = loop.runtime.sim
    pts = [_arm_points(sim, r.name, 4 if r.name == robot else 6) for r in loop.cell.robots]
    P = np.vstack(pts)
    way = start + np.linspace(0.0, 1.0, 12)[:, None] * (stop - start)
    return float(np.min(np.linalg.norm(way[:, None] - P[None], axis=2))) - 0.087


def push_towards_singularity(loop, plan, robot: str) -> str | None:
    """deadlock: a box comes at `robot`'s tool from the side opposite u, and the other robot
    is put in the way along u where it can; the detail, or None (tried again next cycle)."""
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
    if _min_gap(loop, robot, start, stop) < PUSH_CLEAR_M:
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
        q_was = sim.joint_positions(other)
        if _block(loop, other, robot, p, u, reach):
            back_at = t + PUSH_APPROACH_S + plan.duration_s + 2.0
            loop.ex.step_hooks.append(_put_back(loop, other, robot, q_was, back_at))
            detail += f"; {other} put in the way until {back_at:.1f} s"
            break
    else:
        detail += "; no other robot could be put in the way"
    return detail


def _put_back(loop, other: str, robot: str, q_was: np.ndarray, at: float):
    """A step hook: from `at` on, the world moves `other` back where it was, once that is
    5 cm clear of `robot`, and only while `other` is still idle (a task the loop has given
    it since is its own)."""
    done = {"v": False}

    def hook(ex) -> None:
        if done["v"] or ex.t < at:
            return
        rt = ex.robots[other]
        if (rt.motion is not None and rt.motion.status == "running") or rt.controller.moving:
            done["v"] = True
            return
        if _clear_of(loop, other, q_was, robot, 0.05, path=False):
            loop.runtime.displace(other, q_was)
            done["v"] = True

    return hook


def _block(loop, other: str, robot: str, p: np.ndarray, u: np.ndarray, reach: float) -> bool:
    """Put `other` (idle) in `robot`'s way: its tool, pointing down, 0.25 m beside a point 50
    to 80 % along `robot`'s planned route (level or 15 cm up; or else along u beyond the
    tool), at least 15 cm from `robot` as it stands and 3 cm from its route; whether it
    could be."""
    from takeapart.world.transforms import pose

    sim = loop.runtime.sim
    ro = loop.cell.robot(other)
    rr = loop.cell.robot(robot)
    route = _others_path(loop, robot)[1:]
    targets = []
    if len(route) > 1:
        P = np.array([rr.kinematics.fk(q)[:3, 3] for q in route])
        for f in (0.5, 0.6, 0.7, 0.8):
            i = int(f * (len(P) - 1))
            d = P[min(i + 1, len(P) - 1)] - P[max(i - 1, 0)]
            side = np.cross(d, [0.0, 0.0, 1.0])
            if np.linalg.norm(side) < 1e-6:
                continue
            side /= np.linalg.norm(side)
            targets += [P[i] + k * BLOCK_SIDE_M * side + [0.0, 0.0, up]
                        for k in (1.0, -1.0) for up in (0.0, 0.15)]  # fmt: skip
    targets += [p + (d + reach) * u + [0.0, 0.0, up] for d in BLOCK_AT_M for up in (0.0, 0.1)]
    for target in targets:
        qo = ro.ik.solve_nearest(pose(tuple(target), (np.pi, 0.0, 0.0)), sim.joint_positions(other))
        if qo is None:
            continue
        if _clear_of(loop, other, qo, robot, 0.15, path=False) and _clear_of(
            loop, other, qo, robot, 0.03
        ):
            loop.runtime.displace(other, qo)
            return True
    return False
