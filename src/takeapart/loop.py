"""The closed loop of the paper's "Framework Overview and Information Flow", for the robots of
a cell, on the simulated world: the place where the world and the planner meet.

    1. perception update: each robot's eye-in-hand camera at its observation pose, the
       detection service (YOLOv8-seg on ONNX, depth fusion) -> the task book's states;
    2. task decomposition and allocation: the lookup table, tools, distance cost, the release
       rule -> the next task and its robot;
    3. predictive planning (the robot's planner, GMM-informed or default) and reactive
       execution (monitor, avoid_collision, replanning) of pick -> carry -> place: pre-grasp,
       a straight descent, grasp (the part attached in the world and in every planning scene),
       lift, transfer above the part's drop-off slot (each area's slots planned once after
       the first scan, `loop_slots`), set down turned to the slot's yaw, release, back to the
       observation pose; straight motions finish, retry or fail with a reason, and a failure
       gets the arm back to a valid state (`loop_motion`);
    4. re-scan: completion is confirmed at the destination by the fixed depth camera's map
       (the drop-off slot occupied) and at the source by the eye-in-hand scan (the part gone);
       repeat until every goal is achieved or reported failed with its reason. A part of the
       cell model not seen yet gets another viewpoint (`loop_views`), and one never seen is
       reported `never detected` under its cell id (`loop_model`).

Perception is the real pipeline; the simulated world is used only to render the cameras, to
carry out the grasp (the gripper closes on the body under it) and to judge real contacts.
Who works when is the schedule's (`loop_schedule`): `paper`, one task at a time in the lookup
table's order (the paper's; makespan = sum of tasks), or `concurrent`, every robot at once
whenever precedence allows, each robot's task in a worker of its own on the one clock
(`loop_workers`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from takeapart.execution.executor import ReactiveExecutor
from takeapart.execution.records import GiveUp
from takeapart.execution.replanner import make_planner
from takeapart.grasping import GRASP_CLEARANCE_M
from takeapart.loop_confirm import LoopConfirmation
from takeapart.loop_model import match_components, never_detected, outside_the_arms, set_down
from takeapart.loop_motion import APPROACH_M, LoopMotions
from takeapart.loop_schedule import LoopSchedule, cell_policy
from takeapart.loop_slots import DropoffSlots, SlotReach, lies_on, plan_areas
from takeapart.loop_views import MAX_EXTRA_SCANS, LoopViews
from takeapart.perception.detection import Detection
from takeapart.perception.service import DetectionService
from takeapart.perception.workspace import WorkspaceMap
from takeapart.planning import goals
from takeapart.planning.learned_goal import store_scorer
from takeapart.recording import Recorder
from takeapart.robots.tcp import tcp_path_length
from takeapart.runtime.fast import FastPaths
from takeapart.sim.runtime import SimRuntime
from takeapart.tasks.allocation import RobotCapability
from takeapart.tasks.lookup import LookupTable
from takeapart.tasks.objects import TaskState
from takeapart.tasks.placement import AreaFull
from takeapart.tasks.state import TaskBook
from takeapart.world.cell import Box, Cell

LIFT_M = 0.15

LOST_SEARCH_M = 0.6  # a part lost on the way is looked for this far from where it was lost

GOAL_IK = ("auto", "moveit", "nearest", "sampled", "learned")
GOAL_RETRIES = 3


def default_goal_ik(planner: str) -> str:
    """How a pose goal (pre-grasp, above the drop-off) becomes joint goals, per planner:

    - "moveit" for the default planner, MoveIt's behaviour for a pose goal: every valid IK
      branch (in the executor scene with the loop's margin, in an order drawn from the loop's
      goal rng, at most `goals.MOVEIT_MAX_GOAL_SAMPLES`) is a goal state, a root of
      RRTConnect's goal tree; the first connection wins and simplification follows
      (`planning.goals.moveit_goal_states`, `planning.ompl_planner`). Replans of the motion
      re-offer the set (`execution.replanner`). Under the condition-number limit only the
      goal states on the start's branch can be reached, and only those are planned to
      (`planning.condition_limit.start_branch_goal_states`);
    - "learned" for the GMM-informed planner: the branch the model's demonstrations ended on
      (`planning.learned_goal`; the nearest valid one where that one is not valid or the
      model keeps no configurations);
    - "nearest" (an option; the GMM's rule before the demonstrations carried their joint
      configurations): the valid solution nearest the start;
    - "sampled" (a named option only): one uniformly drawn valid branch per attempt, the
      baseline's rule before issue 17 (a new draw when no plan reaches it, at most
      `GOAL_RETRIES` times)."""
    return "moveit" if planner == "default" else "learned"


@dataclass
class ObjectRecord:
    id: str
    label: str
    robot: str
    t_start: float
    t_end: float | None = None
    status: str = "running"
    reason: str = ""
    replans: int = 0
    near_collisions: int = 0
    path_length_m: float = 0.0
    motions: list = field(default_factory=list)
    cell_id: str | None = None  # the cell model's component this object stands for

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in ("id", "cell_id", "label", "robot")}
        d["time_s"] = None if self.t_end is None else self.t_end - self.t_start
        rest = ("path_length_m", "replans", "near_collisions", "status", "reason")
        return d | {k: getattr(self, k) for k in rest}


class DisassemblyLoop(LoopSchedule, LoopMotions, LoopViews, LoopConfirmation):
    def __init__(
        self,
        cell: Cell,
        planner: str = "gmm",
        seed: int = 0,
        service: DetectionService | None = None,
        table: LookupTable | None = None,
        count_planning_time: bool = True,
        progress: Callable[[str], None] | None = None,
        record: bool = True,
        goal_ik: str = "auto",
        fast: FastPaths | None = None,
        max_extra_scans: int = MAX_EXTRA_SCANS,
        runtime: SimRuntime | None = None,
        give_up: GiveUp | None = None,
        schedule: str = "paper",
        sampler: str = "efficient",
        depth_sigma: Callable[[np.ndarray], np.ndarray] | None = None,  # the map's (WorkspaceMap)
    ):
        self.cell = cell
        self.planner = planner
        self.sampler = sampler  # the GMM-informed planner's (`make_planner`)
        if goal_ik not in GOAL_IK:
            raise ValueError(f"goal_ik: expected one of {', '.join(GOAL_IK)}, got '{goal_ik}'")
        self.goal_ik = default_goal_ik(planner) if goal_ik == "auto" else goal_ik
        self.goal_rng = np.random.default_rng([seed, 7])
        self.seed = seed
        fast = fast if fast is not None else FastPaths()
        tools = {r.tool.name for r in cell.robots}
        self.table = table if table is not None else LookupTable.default(known_tools=tools)
        self.policy = cell_policy(cell, schedule, self.table)  # raises on an unknown schedule
        # the cell the loop works: simulated here; it is reached only through the runtime's
        # robots, grippers and cameras (its truth stays in the world: `SimRuntime.seal`)
        q0 = {r.name: r.observation for r in cell.robots}
        self.runtime = runtime if runtime is not None else SimRuntime(cell, fast=fast, q0=q0)
        self.ex = ReactiveExecutor(
            cell,
            self.runtime,
            make_planner(cell, planner, seed, sampler=sampler),
            count_planning_time=count_planning_time,
            wmap=WorkspaceMap(cell, prune_filter=fast.filter, reuse_rays=fast.map,
                              depth_sigma=depth_sigma),  # fmt: skip
            skip_same_frame=fast.map,
            give_up=give_up,
        )
        self.service = service or DetectionService.for_sensor(
            depth_sigma, screw_pass=cell.spec.perception.screw_pass)
        self.schedule = schedule
        self._taken: set[str] = set()  # tasks whose part the tool is meant to meet now
        self._made_way: set[str] = set()  # robots moved out of another's way (loop_motion)
        self.book = TaskBook.empty(self.table)
        self.progress = progress or (lambda msg: None)
        self.objects: list[ObjectRecord] = []
        self.failed: list[dict] = []
        self.placed_boxes: list[Box] = []
        self.scans = 0
        self.outages: list[dict] = []
        self.extents: dict[str, np.ndarray] = {}
        # the drop-off slots, planned once per area after the first scan (`loop_slots`)
        self.slots = DropoffSlots(cell, self.ex.wmap.map.is_occupied, table=self.table)
        self.slot_reach = SlotReach(cell)
        self.slot_of: dict[str, tuple[str, object]] = {}  # task id -> (label, its Slot)
        # the cell model beside the book: first-seen positions, object id -> component id
        self.first_seen: dict[str, tuple[str, np.ndarray]] = {}
        self.cell_ids: dict[str, str] = {}
        self.given_up: dict[str, str] = {}  # task id -> reason; never attempted again
        self.release_frames: dict = {}  # task id -> its wrist camera's frame above the slot
        # re-scans from other viewpoints (`loop_views`)
        self.max_extra_scans = max_extra_scans
        self.extra_scans = 0
        self.view_motions: list = []
        self._views_at: dict = {}  # None (about the pack) or a point -> its viewpoints
        self._tried: set[tuple[str, str]] = set()
        meta = {"planner": planner, "seed": seed}
        self.recorder = Recorder(self.ex, world=self.runtime, meta=meta) if record else None

    # -- perception ---------------------------------------------------------------------------
    def scan(self, at_destination: tuple[str, ...] = ()) -> list[Detection]:
        w0 = time.perf_counter()
        cams = self.runtime.hand_cameras
        frames = {cams[r.name].name: cams[r.name].capture() for r in self._scanning_robots()}
        res = self.service.query(frames)
        self.ex.times.scans += time.perf_counter() - w0
        self.scans += 1
        for o in res.outages:
            self.outages.append({"t": self.ex.t, "camera": o.camera, "reason": o.reason})
        # parts already set down are known and are not the pack's anymore:
        tracked = self.book.objects  # a lost part that fell onto an area is retaken from there
        dets = [d for d in res.detections if not set_down(self.cell, d, self.placed_boxes, tracked)]
        dets = self._plausible(dets)  # loop_views: none of what is no part of the pack
        dets = self._near_working_arms(dets)  # none on an arm at work or in its tool
        arms = [(r, self.ex.robots[r.name].controller.q) for r in self.cell.robots]
        dets = self._outside_arms(dets, arms)  # loop_views: no task for an arm seen as a part
        self.book = self.book.update(dets, at_destination=at_destination)
        for o in self.book.objects:
            self.first_seen.setdefault(o.id, (o.label, np.asarray(o.position, float).copy()))
        self.cell_ids = match_components(self.cell.components, self.first_seen)
        for o in self.book.objects:  # the size of each instance: its latest whole view's
            if o.extent is not None:
                self.extents[o.id] = np.asarray(o.extent, float)
        boxes = [
            Box(f"seen_{o.id}", o.T_world_obj, self.extents.get(o.id, np.full(3, 0.05)))
            for o in self.book.objects
            if o.state != TaskState.COMPLETED and o.id not in self._taken
        ]
        boxes = outside_the_arms(boxes, arms, lambda b: self._event("", "phantom", b.name))
        self.ex.set_known_objects(boxes + self.placed_boxes)
        if self.recorder is not None:
            self.recorder.add_detections(res.detections)
            self.recorder.add_task_states(self.book.states())
        return dets

    # -- one task -----------------------------------------------------------------------------
    def _capabilities(self) -> list[RobotCapability]:
        """Each robot's tool, TCP now, reach (analytic IK to a top-down TCP 0.10 m above a
        point, cached per robot and point for the whole run) and drop-off centres, so that a
        task goes only to a robot that reaches both its part and its drop-off."""
        from takeapart.planning.reachable import reach_predicate

        if not hasattr(self, "_reach"):
            self._reach = {r.name: reach_predicate(r) for r in self.cell.robots}
        places = {label: d.center for label, d in self.cell.dropoffs.items()}
        return [
            RobotCapability.from_pose(
                r.name, {r.tool.name}, r.kinematics.fk(self.ex.robots[r.name].controller.q),
                reaches=self._reach[r.name], places=places, busy_s=self._busy_s(r.name),
                sets_down=lambda label, name=r.name: self._sets_down(name, label),
            )
            for r in self.cell.robots
        ]

    def _reaches_slot(self, robot: str, label: str, task_id: str | None = None) -> Callable:
        """A slot that `robot` reaches (for `task_id`: one no other part still to take lies on)."""
        height = self.slots.heights.get(label, 0.05)
        rest = [] if task_id is None else [
            o for o in self.book.objects if o.state == TaskState.PENDING and o.id != task_id]
        return lambda s: self.slot_reach(robot, s, height) and not lies_on(s, rest, self.extents)

    def _sets_down(self, robot: str, label: str) -> bool:
        """Whether `robot` reaches a free slot of `label`'s area (an area not planned yet,
        or with no free slot, is the slot planner's to answer: True)."""
        free = self.slots.free(label) if label in self.slots.plans else []
        return not free or any(map(self._reaches_slot(robot, label), free))

    def _move(self, robot: str, q_goal: np.ndarray, label: str, stage: str, rec: ObjectRecord,
              goal_states: np.ndarray | None = None):  # fmt: skip
        m = self.ex.move(robot, q_goal, label, stage=stage, goal_states=goal_states)
        self._wait(robot, 180.0)
        rec.motions.append(m)
        rec.replans += m.replans
        rec.near_collisions += m.near_collisions
        rec.path_length_m += tcp_path_length(self.cell.robot(robot), np.asarray(m.q_path))
        if m.status != "done":
            raise RuntimeError(f"{label}: {m.reason}")

    def _goal_q(self, robot: str, T_world_tcp: np.ndarray, q_ref: np.ndarray, stage: str):
        """The joint goal for a pose goal, by the loop's goal policy (`default_goal_ik`):
        the rules live in `planning.goals`; validity is checked in this robot's executor scene
        with the loop's 0.02 m margin. "moveit": the goal states (n, 6), drawn from the loop's
        goal rng; the other policies: one configuration (6,); None: no IK solution."""
        check = goals.SceneCheck(self.ex.robots[robot].fast)
        score = store_scorer(self.cell, robot, stage) if self.goal_ik == "learned" else None
        return goals.goal_configuration(
            self.goal_ik, self.cell.robot(robot), check, T_world_tcp, q_ref, self.goal_rng, score
        )

    def _move_to_pose(self, robot, T, q_ref, label, stage, rec, unreachable: str) -> None:
        """A motion to a pose goal. "moveit": one motion offered every goal state (its replans
        re-offer them). "sampled": a goal that no plan reaches is replaced by another branch
        (a new request with a new goal state), at most `GOAL_RETRIES` times."""
        tries = GOAL_RETRIES if self.goal_ik == "sampled" else 1
        for k in range(tries):
            q = self._goal_q(robot, T, q_ref, stage)
            if q is None:
                raise RuntimeError(unreachable)
            try:
                self._move_to_goal(robot, q, label, stage, rec)
                return
            except RuntimeError as exc:
                other = self._blocking_robot(robot, str(exc))  # loop_motion: it makes way
                if other is not None and self._make_way(other, robot, q, f"for {robot}: {label}"):
                    q = self._goal_q(robot, T, q_ref, stage)
                    if q is not None:
                        self._move_to_goal(robot, q, label, stage, rec)
                        return
                if k == tries - 1 or "no path" not in str(exc):
                    raise

    def _move_to_goal(self, robot: str, q: np.ndarray, label: str, stage: str, rec) -> None:
        """`_move` to what `_goal_q` gave: goal states (n, 6), or one configuration (6,)."""
        states = q if q.ndim == 2 else None
        self._move(robot, q if states is None else q[0], label, stage, rec, states)

    def _wait(self, robot: str, max_time: float) -> None:
        """Step the cell until `robot`'s motion has ended (the others go on meanwhile)."""
        self._run(lambda: not self.ex.busy(robot), max_time)
        if self.ex.busy(robot):
            self.ex.abort(robot, f"not done after {max_time:.0f} s")

    def _tcp(self, robot: str) -> np.ndarray:
        """The TCP pose the joint states give (forward kinematics of the arm's report)."""
        return self.cell.robot(robot).kinematics.fk(self.runtime.robots[robot].read().q)

    def do_task(self, task_id: str, robot: str) -> ObjectRecord:
        obj = self.book.get(task_id)
        r = self.cell.robot(robot)
        rec = ObjectRecord(task_id, obj.label, robot, self.ex.t, cell_id=self.cell_ids.get(task_id))
        self.objects.append(rec)
        size = self.extents.get(task_id, np.full(3, 0.05))
        # the grasp's x axis along the part's long side; the part is set down in the next free
        # slot of its class's area, turned to the slot's yaw about the tool's z axis
        T_pre, T_grasp = self._pick_poses(task_id, robot)
        try:
            sl = self.slots.take(obj.label, task_id, size,
                                 self._reaches_slot(robot, obj.label, task_id))
        except AreaFull as exc:
            # no room left for this part (measured larger, or more parts than planned): it
            # stays where it is, with the reason; nothing has moved
            rec.status, rec.reason, rec.t_end = "failed", str(exc), self.ex.t
            self.given_up[task_id] = str(exc)
            self.failed.append({"id": task_id, "reason": str(exc)})
            self._event(robot, "task_failed", f"{task_id}: {exc}")
            return rec
        self.slot_of[task_id] = (obj.label, sl)
        self.book = self.book.start(task_id, robot, self._dest_pose(sl, size))
        self._event(robot, "task_start", f"{task_id} -> slot {sl.index} of {obj.label}")
        setting_down = False
        try:
            part = (np.linalg.inv(T_grasp) @ np.asarray(obj.T_world_obj, float), size)
            self._reserve(robot, [(f"pick {task_id}", [T_pre, T_grasp])], part)  # loop_schedule
            self._move_to_pose(robot, T_pre, r.observation, f"{task_id}: to pre-grasp",
                               "pick", rec, "pre-grasp out of reach")  # fmt: skip
            # the target leaves the known objects: the tool is meant to meet it now
            self._taken.add(task_id)
            self.ex.set_known_objects(
                [b for b in self.ex.known_boxes if b.name != f"seen_{task_id}"]
            )
            # where the tool meets the part: its footprint and the column above it; on a
            # part turned on the table, the footprint's world box and one map voxel more (a
            # neighbour's voxels reach up to a voxel nearer than its faces, and the lift of
            # a module turned 42 deg stopped at its corner, 6 mm from the next module's)
            c = np.asarray(obj.T_world_obj)[:3, 3]
            box = np.abs(np.asarray(obj.T_world_obj)[:2, :2]) @ (size[:2] / 2)
            h = np.maximum(0.5 * np.max(size[:2]) + 0.04, box + self.ex.wmap.resolution + 0.01)
            region = (c - [*h, size[2]], c + [*h, APPROACH_M + LIFT_M + 0.2])
            # the tool opens over the part, descends and closes on what is under it; the part
            # then sits in the tool where perception saw it, drawn GRASP_CLEARANCE_M up onto
            # the tool, relative to the TCP that the joint states give
            self.ex.open_gripper(robot)
            self._straight(robot, T_grasp, rec, region)
            T_obj = np.array(obj.T_world_obj, float)
            T_obj[2, 3] += GRASP_CLEARANCE_M
            T_tcp_part = np.linalg.inv(self._tcp(robot)) @ T_obj
            if not self.ex.grasp(robot, task_id, size, T_tcp_part):
                raise RuntimeError("nothing to grasp under the pre-grasp: the gripper closed empty")
            self._lift(robot, T_grasp, (LIFT_M, APPROACH_M), rec, region)
            setting_down = True  # from here on the part is let go of away from its source
            sl, T_above, slot_region = self._set_down(robot, task_id, obj.label, sl, T_grasp,
                                                      size, rec, T_tcp_part)  # fmt: skip
            if self.ex.held(robot) is None:
                raise RuntimeError(f"part lost: the gripper no longer holds {task_id}")
            # the part set down: where the tool held it at the release, its measured size
            placed = Box(f"placed_{task_id}", self._tcp(robot) @ self.ex.held(robot)[2], size)
            self.ex.open_gripper(robot)
            self._straight(robot, T_above, rec, slot_region)
            self._look_at_placed(robot, task_id, placed, rec)  # where no fixed camera sees it
            self._release_regions(robot)
            # once the tool is clear, the part set down is a known object like the others; the
            # fixed camera confirms it there after the task (`_confirmed_at_destination`)
            self.placed_boxes.append(placed)
            self.ex.set_known_objects(self.ex.known_boxes + [placed])
            self._move(robot, r.observation, f"{task_id}: back to observation", "pick", rec)
            self.book = self.book.finish(task_id)
            rec.status = "done"
            self._event(robot, "task_end", task_id)
        except RuntimeError as exc:
            rec.status, rec.reason = "failed", str(exc)
            lost = "part lost" in rec.reason
            if lost:  # it lies where it fell: the next scans look for it there, then retake it
                where = self._tcp(robot)[:3, 3]
                self.book = self.book.fail(task_id, str(exc), lost_at=[*where[:2], obj.position[2]],
                                           search_gate_m=LOST_SEARCH_M)  # fmt: skip
                self._event(robot, "part_lost", f"{task_id} near ({where[0]:.2f}, {where[1]:.2f})")
            else:
                self.book = self.book.fail(task_id, str(exc))
            self.failed.append({"id": task_id, "reason": str(exc)})
            self._event(robot, "task_failed", f"{task_id}: {exc}")
            if not setting_down or lost:  # nothing is at the slot: it is free again
                self.slots.give_back(obj.label, task_id)
            else:  # let go of away from its source: a retry from there would find nothing
                self.given_up[task_id] = str(exc)
                self.slots.invalidate(obj.label)  # what stopped it may still stand there
            # get the arm home, from a valid state, so that the other robots' work goes on
            self._recover(robot, rec)
        self._taken.discard(task_id)
        rec.t_end = self.ex.t
        return rec

    @staticmethod
    def _dest_pose(sl, size: np.ndarray) -> np.ndarray:
        """Where the part's centre will be in its slot (the slot is on the surface)."""
        T = np.eye(4)
        T[:3, 3] = sl.center + [0.0, 0.0, size[2] / 2]
        return T

    def _plan_areas(self) -> None:
        """Every drop-off area planned once, after the first scan (`loop_slots.plan_areas`);
        a full area gives every part of its class up before anything moves, the other classes
        go on."""
        for why, ids in plan_areas(self.slots, self.book, self.extents).values():
            self._event("", "area_full", why)
            for i in ids:
                self.given_up[i] = why
                self.failed.append({"id": i, "reason": why})

    def _event(self, robot: str, kind: str, detail: str) -> None:
        if self.recorder is not None:
            self.recorder.event(robot, kind, detail)
            self.recorder.add_task_states(self.book.states())

    def recording(self) -> dict | None:
        """The run's recording (takeapart.recording), for replays and swept volumes."""
        return None if self.recorder is None else self.recorder.to_dict()

    # -- the loop -----------------------------------------------------------------------------
    def run(self, max_tasks: int = 30) -> dict:
        wall0 = time.perf_counter()
        self.ex.scan()
        self.scan()
        self._plan_areas()
        self._run_tasks(max_tasks)
        wall = time.perf_counter() - wall0
        return self.results(wall)

    def results(self, wall_s: float) -> dict:
        done = [o for o in self.objects if o.status == "done"]
        states = self.book.states()
        completed = sorted(i for i, s in states.items() if s == TaskState.COMPLETED)
        # the final outcome: a task that failed once and was done on its retry is done
        last: dict[str, dict] = {}  # one entry per task: its last failure's reason
        for f in self.failed:
            if f["id"] not in completed:
                last.pop(f["id"], None)
                last[f["id"]] = dict(f)
        failed = list(last.values())
        for i, s in states.items():
            if s != TaskState.COMPLETED and not any(f["id"] == i for f in failed):
                failed.append({"id": i, "reason": f"left {s.value}"})
        for f in failed:
            f["cell_id"] = self.cell_ids.get(f["id"])
        # a part of the cell model that no scan detected: never silently absent
        for cid in never_detected(self.cell.components, self.cell_ids):
            failed.append({"id": cid, "reason": "never detected", "cell_id": cid})
        return {
            "planner": self.planner,
            "seed": self.seed,
            "goal_ik": self.goal_ik,
            "schedule": self.schedule,
            "release": self.policy.to_dict(),
            "completed": completed,
            "failed": failed,
            "objects": [o.to_dict() for o in self.objects],
            "makespan_s": self.ex.t,
            "path_length_m": float(sum(o.path_length_m for o in done)),
            "collisions": len(self.runtime.real_contacts),
            # None where no control cycle ran (nothing reachable): nothing was judged
            "min_separation_m": _finite_or_none(self.runtime.min_separation),
            "scans": self.scans,
            "extra_scans": self.extra_scans,
            "outages": self.outages,
            "wall_s": wall_s,
            # wall time of the loop, first scan to last confirmation, and of its parts
            "loop_wall_s": wall_s,
            "wall_parts_s": self.ex.times.as_dict(),
        }

    def close(self) -> None:
        self.runtime.close()


def _finite_or_none(x: float) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None
