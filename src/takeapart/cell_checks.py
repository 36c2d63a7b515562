"""The cell's self-checks (`takeapart cell`): does the built cell hang together?

Where the simulated world and the planner's models meet, so it lives beside `loop.py`, not in
either layer. Each check is a name, a verdict and a sentence that says what was measured.

The checks are meant to predict the run: a cell that passes and then fails in `takeapart run`
is a bug here. So they ask what the run will ask: each part reachable (and free of collision)
by a robot that carries the lookup table's tool for its class, every drop-off able to hold its
class side by side (`takeapart.tasks.placement.plan_slots`) and reachable at each slot, each
part found by the real detector (not the simulator's segmentation) from some observation
pose, and the replicas' distances right for every pair of robots. The checks may read the
cell's truth: they check the cell, not the loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from takeapart.grasping import top_down_grasp
from takeapart.loop_slots import class_gap_m, clear_of_bases
from takeapart.planning.scene import PlanningScene
from takeapart.planning.sphere_scene import set_down_gap_m
from takeapart.reach_checks import (
    _q_ref,
    _reach,
    _scene_at_observation,
    grasp_poses,
    slot_reachable,
)
from takeapart.robots.urdf import TCP_LINK
from takeapart.tasks.lookup import LookupTable
from takeapart.tasks.placement import AreaFull, SlotPlan, plan_slots
from takeapart.world.cell import Cell
from takeapart.world.sim import Frame, SimulatedCell
from takeapart.world.transforms import pose

DETECTION_MATCH_M = 0.05  # a detection of the label within this (xy) of the true centre


@dataclass(frozen=True)
class Check:
    name: str
    passed: bool
    detail: str


def run_checks(
    cell: Cell,
    sim: SimulatedCell,
    frames: dict[str, Frame],
    table: LookupTable | None = None,
    service=None,
    detector: bool = True,
) -> list[Check]:
    """All the checks. `frames`: every camera rendered with each robot at its observation
    pose. `table`: the lookup table (default: the built-in one, for the cell's tools).
    `service`: a `DetectionService` (default: a new one); `detector=False` leaves the
    detector check out (the random-cell generator runs it last, on survivors only)."""
    checks: list[Check] = []
    if table is None:
        table = LookupTable.default(known_tools={r.tool.name for r in cell.robots})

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

    checks.append(_replicas(cell, sim))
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

    checks.append(components_reachable_by_their_tool(cell, table))
    checks.append(precedence_releasable(cell, table))
    plans, held = dropoffs_hold_their_parts(cell)
    checks.append(held)
    checks.append(dropoffs_reachable_by_their_tool(cell, table, plans))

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
    if detector:
        seen = detections_by_frame(cell, frames, service)
        checks.append(detector_sees_every_component(cell, seen))
        checks.append(dropoffs_hold_the_measured_parts(cell, seen))
    return checks


def render_observation(cell: Cell, sim: SimulatedCell) -> dict[str, Frame]:
    """Every robot at its observation pose (home without one), every camera rendered once."""
    for r in cell.robots:
        sim.set_joint_positions(r.name, _q_ref(r))
    frames: dict[str, Frame] = {}
    for r in cell.robots:
        if r.camera is not None:
            frames[r.camera.name] = sim.render_robot_camera(r.name)
    for cam in cell.cameras:
        frames[cam.name] = sim.render_fixed_camera(cam.name)
    return frames


def check_cell(
    cell: Cell, table: LookupTable | None = None, service=None
) -> tuple[list[Check], dict[str, Frame]]:
    """Build the simulated cell, render at the observation poses and run every check."""
    with SimulatedCell(cell) as sim:
        frames = render_observation(cell, sim)
        checks = run_checks(cell, sim, frames, table=table, service=service)
    return checks, frames


def _replicas(cell: Cell, sim: SimulatedCell) -> Check:
    """The exact scene's robot-robot distance agrees with the simulator's, pair by pair: in
    robot a's scene only b's replica (the others' would hide b's distance behind theirs)."""
    if len(cell.robots) < 2:
        return Check("replica_distance_matches_simulator", True, "one robot: no replica")
    for r in cell.robots:
        sim.set_joint_positions(r.name, _q_ref(r))
    worst, where, ok = -1.0, "", True
    bad = []
    for i, a in enumerate(cell.robots):
        for b in cell.robots[i + 1 :]:
            scene = PlanningScene(cell, a.name)
            scene.replicas = {b.name: scene.replicas[b.name]}
            scene.set_joint_state(b.name, _q_ref(b))
            d_scene = scene.distances(_q_ref(a)).d_robot
            d_sim = sim.min_distance_between_robots(a.name, b.name)
            err = abs(d_scene - d_sim)
            if err >= 2e-3:
                ok = False
                bad.append(f"{a.name}-{b.name}: scene {d_scene:.4f} m, simulator {d_sim:.4f} m")
            if err > worst:
                worst = err
                where = f"{a.name}-{b.name}: scene {d_scene:.4f} m, simulator {d_sim:.4f} m"
    n = len(cell.robots) * (len(cell.robots) - 1) // 2
    detail = "; ".join(bad) if bad else f"{n} pair(s), worst {where}"
    return Check("replica_distance_matches_simulator", ok, detail)


def _tool_of(table: LookupTable, label: str) -> str | None:
    return table.tool(label) if label in table else None


def components_reachable_by_their_tool(cell: Cell, table: LookupTable) -> Check:
    """Each enabled part's pre-grasp and grasp have IK, free of collision in the robot's
    scene (the others at observation), for some robot that carries its class's tool."""
    scenes: dict[str, PlanningScene] = {}
    bad = []
    for c in cell.components:
        tool = _tool_of(table, c.label)
        if tool is None:
            bad.append(f"{c.id}: class '{c.label}' not in the lookup table")
            continue
        robots = [r for r in cell.robots if r.tool.name == tool]
        if not robots:
            bad.append(f"{c.id}: no robot carries {tool}")
            continue
        why = []
        for r in robots:
            scene = scenes.setdefault(r.name, _scene_at_observation(cell, r.name))
            T_grasp, T_pre = grasp_poses(r, c.T_world_part, c.size)
            reason = _reach(r, scene, {"pre-grasp": T_pre, "grasp": T_grasp})
            if reason is None:
                break
            why.append(f"{r.name} {reason}")
        else:
            bad.append(f"{c.id} ({tool}): {', '.join(why)}")
    return Check(
        "components_reachable_by_their_tool",
        not bad,
        "; ".join(bad) if bad else "every part's pre-grasp and grasp reachable with its tool",
    )


def precedence_releasable(cell: Cell, table: LookupTable) -> Check:
    """The cell file's relations by id can all be released under the main job's schedule
    (`concurrent`); the detail names a schedule that refuses them (`paper` releases by
    priority) and why (`tasks.cell_precedence.check_cell_precedence`)."""
    from takeapart.errors import ConfigError
    from takeapart.loop_schedule import schedule_policy
    from takeapart.tasks.cell_precedence import cell_relations, check_cell_precedence

    refused = {}
    for schedule in ("concurrent", "paper"):
        try:
            check_cell_precedence(cell, table, schedule_policy(schedule, table))
        except ConfigError as exc:
            refused[schedule] = f"{exc.field}: {exc.problem}"
    n = len(cell_relations(cell))
    detail = "; ".join(f"--schedule {s} refuses {why}" for s, why in refused.items())
    return Check("precedence_releasable", "concurrent" not in refused,
                 detail or f"{n} relation{'s' if n != 1 else ''} by id, releasable")  # fmt: skip


def class_sizes(cell: Cell) -> dict[str, list[np.ndarray]]:
    """The enabled parts' sizes, by class."""
    out: dict[str, list[np.ndarray]] = {}
    for c in cell.components:
        out.setdefault(c.label, []).append(c.size)
    return out


SIZE_ALLOWANCE_M = 0.01
"""What the parts' detected extents may exceed their true sizes by: the loop plans the slots
from what perception measured (a 0.22 m module measured 0.223 m), so the check plans with
this much more, or a cell that passes could still end AreaFull in the run."""


def measured_sizes(sizes: list[np.ndarray]) -> list[np.ndarray]:
    """Part sizes as the loop may measure them (`SIZE_ALLOWANCE_M` on each side length)."""
    return [np.asarray(s, float) + [SIZE_ALLOWANCE_M, SIZE_ALLOWANCE_M, 0.0] for s in sizes]


def plan_class_slots(
    label: str, center, size, yaw: float, sizes: list, cell=None, gap_m: float | None = None
) -> SlotPlan:
    """The slots a class's area must offer, as the self-checks and random cells plan them:
    the parts as the loop may measure them, the set-down's gap (`gap_m`, default: with a
    `cell` the loop's `loop_slots.class_gap_m`, else `set_down_gap_m`), with a `cell` only
    the places clear of its robots' bases (`loop_slots.clear_of_bases`)."""
    usable = None if cell is None else clear_of_bases(cell, max(float(s[2]) for s in sizes))
    if gap_m is None:
        gap_m = set_down_gap_m(sizes) if cell is None else class_gap_m(cell, label, sizes)
    return plan_slots(label, np.asarray(center, float), np.asarray(size, float),
                      measured_sizes(sizes), yaw=yaw, gap_m=gap_m, usable=usable)  # fmt: skip


def dropoffs_hold_their_parts(cell: Cell) -> tuple[dict[str, SlotPlan], Check]:
    """Each class's drop-off holds all its enabled parts side by side (`plan_slots`)."""
    plans: dict[str, SlotPlan] = {}
    bad = []
    for label, sizes in class_sizes(cell).items():
        d = cell.dropoffs.get(label)
        if d is None:
            bad.append(f"{label}: {len(sizes)} part(s), no drop-off")
            continue
        try:
            plans[label] = plan_class_slots(label, d.center, d.size, d.yaw, sizes, cell)
        except AreaFull as exc:
            bad.append(str(exc))
    detail = (
        "; ".join(bad)
        if bad
        else ", ".join(
            f"{k} {len(sizes)}/{len(plans[k])}" for k, sizes in class_sizes(cell).items()
        )
    )
    return plans, Check("dropoffs_hold_their_parts", not bad, detail)


def dropoffs_reachable_by_their_tool(
    cell: Cell, table: LookupTable, plans: dict[str, SlotPlan]
) -> Check:
    """Every planned slot's set-down and the pose above it have IK for a robot with the
    class's tool (at the class's tallest part), more than the monitor's contact margin from
    collision there with the part in the tool (the other robots at observation): a slot
    beside the robot's own base has IK, but the arm folds over it and the part it carries
    meets its own upper arm. And every part is reached, with a slot of its class, by one
    robot: one robot reaching the part and another its slots would leave the part in the
    run (a random cell's module, reached by one vacuum robot only, whose slots only the
    other reached)."""
    sizes = class_sizes(cell)
    scenes: dict[str, PlanningScene] = {}
    bad = []
    n = 0
    slot_robots: dict[str, set[str]] = {}  # label -> robots that reach one of its slots
    for label, plan in plans.items():
        tool = _tool_of(table, label)
        robots = [r for r in cell.robots if r.tool.name == tool]
        height = max(float(s[2]) for s in sizes[label])
        reached = slot_robots.setdefault(label, set())
        for slot in plan.slots[: len(sizes[label])]:
            n += 1
            why = []
            for r in robots:
                reason = slot_reachable(cell, r, slot, height, scenes)
                if reason is None:
                    reached.add(r.name)
                else:
                    why.append(f"{r.name} {reason}")
            if len(why) == len(robots):
                tried = "; ".join(why) if why else "no robot"
                bad.append(f"{label} slot {slot.index} ({tool}; {tried})")
    for c in cell.components:
        tool = _tool_of(table, c.label)
        if tool is None or c.label not in slot_robots or not slot_robots[c.label]:
            continue  # said by the other checks
        robots = [r for r in cell.robots if r.tool.name == tool]
        part = []
        for r in robots:
            if r.name not in scenes:
                scenes[r.name] = _scene_at_observation(cell, r.name)
            scene = scenes[r.name]
            T_grasp, T_pre = grasp_poses(r, c.T_world_part, c.size)
            if _reach(r, scene, {"pre-grasp": T_pre, "grasp": T_grasp}) is None:
                part.append(r.name)
        by_slot = ", ".join(sorted(slot_robots[c.label]))
        if part and not set(part) & slot_robots[c.label]:
            bad.append(f"{c.id}: its part reached by {', '.join(part)}, its drop-off's slots "
                       f"by {by_slot}, never by one robot")  # fmt: skip
    return Check(
        "dropoffs_reachable_by_their_tool",
        not bad,
        f"unreachable: {'; '.join(bad)}" if bad else f"{n} slot(s) reachable with their tool",
    )


def detections_by_frame(cell: Cell, frames: dict[str, Frame], service=None) -> dict[str, list]:
    """The real detector once on each eye-in-hand frame at the observation poses: camera name
    -> its detections (both detector checks read these; one inference a frame), with the
    screw pass where the cell's `perception` asks for it, as the loop's service."""
    if service is None:
        from takeapart.perception.service import DetectionService

        service = DetectionService.for_sensor(None, screw_pass=cell.spec.perception.screw_pass)
    cams = [r.camera.name for r in cell.robots if r.camera is not None and r.camera.name in frames]
    return {name: service.query({name: frames[name]}).detections for name in cams}


def _matches(c, dets: list) -> list:
    """Detections of c's label within DETECTION_MATCH_M (xy) of its true centre."""
    p = c.T_world_part[:2, 3]
    return [
        d
        for d in dets
        if d.label == c.label and np.linalg.norm(d.position[:2] - p) < DETECTION_MATCH_M
    ]


def dropoffs_hold_the_measured_parts(cell: Cell, seen: dict[str, list]) -> Check:
    """The loop plans each drop-off from the extents perception measures, not from the cell
    model's sizes: a part measured larger (a mask that bleeds into a neighbour on a turned
    pack) can leave an area too small in the run although the model's sizes fit. Plans each
    class with the larger of its model size (`measured_sizes`) and the extent of the
    best-scored detection matched to each part over the frames (the one the loop's merge of
    the cameras keeps)."""
    bad, notes = [], []
    for label, sizes in class_sizes(cell).items():
        d = cell.dropoffs.get(label)
        if d is None:
            continue  # dropoffs_hold_their_parts says so
        measured = []
        for c in (c for c in cell.components if c.label == label):
            size = measured_sizes([c.size])[0]
            near = [x for dets in seen.values() for x in _matches(c, dets) if x.extent is not None]
            if near:
                best = max(near, key=lambda x: x.score)
                e = np.sort(np.asarray(best.extent, float)[:2])[::-1]
                size = np.r_[np.maximum(e, np.sort(size[:2])[::-1]), size[2]]
            measured.append(size)
        try:
            clear = clear_of_bases(cell, max(float(s[2]) for s in sizes))
            plan = plan_slots(label, d.center, d.size, measured, yaw=d.yaw,
                              gap_m=class_gap_m(cell, label, sizes), usable=clear)  # fmt: skip
            notes.append(f"{label} {len(measured)}/{len(plan)}")
        except AreaFull as exc:
            bad.append(str(exc))
    return Check(
        "dropoffs_hold_the_measured_parts",
        not bad,
        "; ".join(bad) if bad else "as measured: " + ", ".join(notes),
    )


def detector_sees_every_component(cell: Cell, seen: dict[str, list]) -> Check:
    """The real detector, frame by frame at the observation poses (`detections_by_frame`):
    each enabled part matched by a detection of its label within DETECTION_MATCH_M (xy) of
    its centre in some frame."""
    found = {c.id for c in cell.components for dets in seen.values() if _matches(c, dets)}
    missing = [c.id for c in cell.components if c.id not in found]
    return Check(
        "detector_sees_every_component",
        bool(seen) and not missing,
        f"never detected in {len(seen)} frame(s): {', '.join(missing)}"
        if missing or not seen
        else f"every part detected in {len(seen)} frame(s)",
    )
