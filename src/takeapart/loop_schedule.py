"""Who works when: the loop's schedules (a mixin of `DisassemblyLoop`).

- `paper`: Table I's strict one-at-a-time order, the paper's (its makespans, 468.0 s and
  429.7 s, are the sums of its per-object times): one task in the whole cell at a time, the
  next one the earliest released in (priority, planned order, robot order), every priority
  level gating the next (`ReleasePolicy(sequential, priority_gates=True)`); after each task
  the cell is re-scanned from every robot's observation pose. Case study III keeps it.
- `concurrent`: every robot works whenever precedence allows: an idle robot starts the first
  released task while the others go on (`ReleasePolicy(concurrent, priority_gates=False,
  list_order=False)`: the table's `after` and its object-level `held_by` gate, the priorities
  order each robot's choice; see `tasks.release`). Among its released tasks a robot takes
  first one whose part lies in no region another robot has reserved (below), then one that
  other robots' tasks wait for (the most first: it frees their work soonest, a critical-path
  rule), then its list's order (the paper's distance cost). Each robot's task runs the same task
  code as under `paper`, in a worker of its own, on the one simulated clock
  (`loop_workers.CooperativeTasks`), so that the reactive layer (the monitor at epsilon,
  yielding with right of way, speed and separation monitoring, avoidance, replanning between
  the robots) meets a robot that really moves. A robot with nothing released waits at its
  observation pose, where it stands in the others' planning scenes as a replica (their plans
  go around it) and where its camera takes the scans.
- `table`: the lookup table's own `release` block.

Where two robots would work next to each other (a part beside another robot's part, two
drop-off slots side by side), they are coordinated by reserving regions: a work volume is the
covering spheres of the arm at the poses it works at (IK nearest its observation pose), with
the part in the tool (a 30 cm cable reaches well beyond the fingers). Before a task's first
motion its robot reserves the volume at the pre-grasp and the grasp; once the part is lifted,
the one above its drop-off slot and at it (the part's is then released, as the arm leaves);
the slot's is released once the tool has lifted off and looked. Two robots' reservations may
not come within `RESERVE_GAP_M` (epsilon + 5 cm) of each other: two arms reaching across each
other to neighbouring places meet there even where their tools are far apart. A robot whose
volume is taken waits at its observation pose until it is free: before its pick it is there
already; a slot taken when the part is lifted sends the arm back there with the part, its
pick region released. Between the regions the reactive layer keeps the arms apart. No
deadlock: a robot waits only at its observation pose and while it holds no region, so a wait
is never for a robot that waits for it; a wait longer than `RESERVE_WAIT_S` fails the task
with its reason.

A re-scan under `concurrent` uses only the wrist cameras of robots not at work in another
task (a camera on an arm at work looks from wherever the arm is), and drops what
they detect under or next to an arm at work (in plan view: a part the arm hides in part is
detected off its place) or in its tool (the part it carries is no part of the pack there):
a missed part is kept by the task book, while a part seen where it is not would become a new
task.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from takeapart.loop_relations import LoopRelations
from takeapart.loop_workers import CooperativeTasks
from takeapart.tasks.cell_precedence import check_cell_precedence
from takeapart.tasks.objects import TaskState
from takeapart.tasks.planner import plan_tasks
from takeapart.tasks.policy import Concurrency, ReleasePolicy
from takeapart.tasks.release import release, released_tasks

SCHEDULES = ("paper", "concurrent", "table")
WORKING_ARM_MARGIN_M = 0.05  # detections this close to an arm at work (or its tool) are dropped
RESERVE_GAP_M = 0.2  # two robots' work volumes closer than this (epsilon + 5 cm) meet
TYPICAL_TASK_S = 14.0  # the default job's measured per-object times: 12.6 to 14.5 s
RESERVE_WAIT_S = 180.0  # the longest a robot waits for a region before its task fails


@dataclass(frozen=True)
class Reservation:
    """A robot's work volume for one stage of a task: the covering spheres of its arm at the
    configurations it works in there (above the place and at it)."""

    robot: str
    what: str  # "pick <id>" or "place <id>"
    centers: np.ndarray  # (S, 3)
    radii: np.ndarray  # (S,)

    @cached_property
    def bound(self) -> tuple[np.ndarray, float]:
        """A sphere around all of the volume's spheres (centre, radius)."""
        c = 0.5 * (self.centers.min(axis=0) + self.centers.max(axis=0))
        return c, float((np.linalg.norm(self.centers - c, axis=1) + self.radii).max())

    @cached_property
    def _answers(self) -> dict[int, tuple[Reservation, bool]]:
        return {}  # id(other) -> (other, whether they meet): volumes do not change

    def meets(self, other: Reservation) -> bool:
        known = self._answers.get(id(other))
        if known is not None and known[0] is other:
            return known[1]
        (c1, r1), (c2, r2) = self.bound, other.bound
        if float(np.linalg.norm(c1 - c2)) - r1 - r2 >= RESERVE_GAP_M + 1e-9:
            met = False  # every pair of spheres is at least this far apart
        else:
            d = np.linalg.norm(self.centers[:, None, :] - other.centers[None, :, :], axis=2)
            met = bool((d - self.radii[:, None] - other.radii[None, :]).min() < RESERVE_GAP_M)
        self._answers[id(other)] = (other, met)
        return met


def box_spheres(T_world_box: np.ndarray, size) -> tuple[np.ndarray, np.ndarray]:
    """Spheres that cover a box: centres along its longest side, from w/2 inside one end to
    w/2 inside the other (w the next side), at most w apart; each reaches every point of the
    slab of the box nearest its centre: half the spacing (or w/2 at the ends) along the side,
    and the half cross-section's diagonal across it."""
    size = np.asarray(size, float)
    order = np.argsort(size)[::-1]
    long, w, h = size[order]
    span = max(long - w, 0.0)
    n = int(np.ceil(span / max(w, 1e-3))) + 1
    axis = T_world_box[:3, order[0]]
    offs = np.linspace(-0.5, 0.5, n) * span
    centres = T_world_box[:3, 3] + offs[:, None] * axis
    along = max(span / max(n - 1, 1), w)  # twice the farthest reach along the side
    return centres, np.full(n, 0.5 * float(np.sqrt(along**2 + w**2 + h**2)))


def schedule_policy(schedule: str, table) -> ReleasePolicy:
    """The release policy of a schedule (module docstring)."""
    if schedule == "paper":
        return ReleasePolicy(Concurrency.SEQUENTIAL, priority_gates=True)
    if schedule == "concurrent":
        return ReleasePolicy(Concurrency.CONCURRENT, priority_gates=False, list_order=False)
    if schedule == "table":
        return table.release
    raise ValueError(f"schedule: expected one of {', '.join(SCHEDULES)}, got '{schedule}'")


def cell_policy(cell, schedule: str, table) -> ReleasePolicy:
    """The schedule's release policy, once the cell's relations by id are known to be
    releasable under it (`tasks.cell_precedence.check_cell_precedence`: a `ConfigError`
    naming the cell file's relation otherwise)."""
    policy = schedule_policy(schedule, table)
    check_cell_precedence(cell, table, policy)
    return policy


class LoopSchedule(LoopRelations):
    workers: CooperativeTasks | None = None
    reservations: dict[str, list[Reservation]]

    # -- regions ------------------------------------------------------------------------------
    def _work_volume(self, robot: str, what: str, poses, part=None) -> Reservation | None:
        """The arm's covering spheres at the TCP poses `poses` (IK nearest its observation
        pose, one pose after the other), with those of the part it holds there (`part`:
        (its pose in the TCP frame, its size)); None where the arm reaches none of them."""
        r = self.cell.robot(robot)
        q_ref, cs, rs = r.observation, [], []
        for T in poses:
            q = r.ik.solve_nearest(np.asarray(T, float), q_ref)
            if q is None:
                continue
            c, rad = r.geometry.spheres_world(r.kinematics.link_poses(q))
            cs.append(c)
            rs.append(rad)
            if part is not None:
                c, rad = box_spheres(np.asarray(T, float) @ part[0], part[1])
                cs.append(c)
                rs.append(rad)
            q_ref = q
        if not cs:
            return None
        return Reservation(robot, what, np.vstack(cs), np.concatenate(rs))

    def _reserve(self, robot: str, regions: list[tuple[str, list]], part=None) -> None:
        """Reserve the work volumes (`what`, its TCP poses) of `robot` holding `part` there
        (see `_work_volume`; module docstring), all at once: it waits while another robot's
        reservation meets any of them; its own earlier reservations are replaced. No-op under
        the one-at-a-time schedules."""
        if self.workers is None:
            return
        mine = [v for what, poses in regions
                if (v := self._work_volume(robot, what, poses, part)) is not None]  # fmt: skip

        def taken() -> list[Reservation]:
            return self._meeting(robot, mine)

        self.reservations.pop(robot, None)
        if taken():
            who = ", ".join(sorted({f"{o.robot} ({o.what})" for o in taken()}))
            what = ", ".join(m.what for m in mine)
            self._event(robot, "region_wait", f"{what}: waits for {who}")
            t0 = self.ex.t
            self._run(lambda: not taken(), RESERVE_WAIT_S)
            if taken():
                raise RuntimeError(f"{what}: its region stayed taken for {RESERVE_WAIT_S:.0f} s")
            self._event(robot, "region_free", f"{what}: after {self.ex.t - t0:.1f} s")
        self.reservations[robot] = mine

    def _reserve_place(self, robot: str, task_id: str, poses, rec) -> None:
        """Reserve the drop-off slot's work volume for the part `robot` holds: at once when it
        is free (the part's own region is released as the arm leaves it); otherwise the arm
        first takes the part back to its observation pose, out of the others' way, lets its
        region go and waits there, so that no robot waits while it holds a region."""
        if self.workers is None:
            return
        held = self.ex.held(robot)
        part = None if held is None else (held[2], held[1])
        what = f"place {task_id}"
        vol = self._work_volume(robot, what, poses, part)
        if vol is not None and self._meeting(robot, [vol]):
            self._release_regions(robot)
            self._event(robot, "region_step_back", f"{what}: to its observation pose to wait")
            self._move(robot, self.cell.robot(robot).observation, f"{task_id}: step back",
                       "place", rec)  # fmt: skip
        self._reserve(robot, [(what, poses)], part)

    def _meeting(self, robot: str, volumes: list[Reservation]) -> list[Reservation]:
        """The other robots' reservations that meet any of `volumes`."""
        return [o for r, rs in self.reservations.items() if r != robot for o in rs
                if any(o.meets(v) for v in volumes)]  # fmt: skip

    def _release_regions(self, robot: str, what: str | None = None) -> None:
        """Release `robot`'s reservations (those whose `what` starts with `what`)."""
        if self.workers is None:
            return
        if what is None:
            self.reservations.pop(robot, None)
        else:
            keep = [o for o in self.reservations.get(robot, []) if not o.what.startswith(what)]
            self.reservations[robot] = keep

    @property
    def concurrent(self) -> bool:
        return self.policy.concurrency == Concurrency.CONCURRENT

    def _run(self, until, max_time: float) -> None:
        """Step the cell until `until()` holds or `max_time` has passed: the executor's own
        loop under `paper`, a hand-over to the other robots' tasks under `concurrent`."""
        if self.workers is None:
            self.ex.run(until=until, max_time=max_time)
        else:
            self.workers.wait(until, max_time)

    def _busy_s(self, robot: str) -> float:
        """How long until `robot` is free, estimated: a typical task's time less what its
        running task has taken so far (0 for an idle robot; `tasks.allocation_time`)."""
        running = [o for o in self.objects if o.robot == robot and o.status == "running"]
        if not running:
            return 0.0
        return max(TYPICAL_TASK_S - (self.ex.t - running[-1].t_start), 0.0)

    # -- who may move, who may look -----------------------------------------------------------
    def _working(self) -> set[str]:
        """Robots in a task of another worker than the one running now."""
        if self.workers is None:
            return set()
        return set(self.workers.active) - {self.workers.current}

    def _movable(self) -> set[str]:
        """Robots that the running code may move (a re-scan from another viewpoint)."""
        names = {r.name for r in self.cell.robots}
        if self.workers is None or self.workers.current is None:
            return names - set(self.workers.active if self.workers else ())
        return {self.workers.current}

    def _scanning_robots(self) -> list:
        """The robots whose wrist cameras a scan uses: every robot not at work in another
        task (at rest at its observation pose, or the robot that scans, wherever its task
        or a re-scan has brought it)."""
        working = self._working()
        return [r for r in self.cell.robots if r.name not in working]

    def _near_working_arms(self, dets: list) -> list:
        """The detections kept: none on or next to an arm at work or in its tool."""
        working = self._working()
        if not working:
            return dets
        from takeapart.planning.sphere_scene import box_signed_distance

        bodies = []  # (sphere centres, radii) of every arm at work, and the boxes they hold
        held = []
        for r in self.cell.robots:
            if r.name not in working:
                continue
            q = self.runtime.robots[r.name].read().q
            bodies.append(r.geometry.spheres_world(r.kinematics.link_poses(q)))
            h = self.ex.held(r.name)
            if h is not None:
                held.append((r.kinematics.fk(q) @ h[2], h[1]))
        kept = []
        for d in dets:
            c = np.asarray(d.T_world_obj, float)[:3, 3]
            size = np.asarray(d.extent if d.extent is not None else np.full(3, 0.05), float)
            # in plan view: a part under an arm is hidden in part, its detection off
            gap = min(
                (float(np.min(box_signed_distance(np.column_stack([cs[:, :2], np.full(
                    len(cs), c[2])]), d.T_world_obj, size) - rs)) for cs, rs in bodies),
                default=np.inf,
            )  # fmt: skip
            inside = any(
                np.all(np.abs((c - T[:3, 3]) @ T[:3, :3]) <= s / 2 + WORKING_ARM_MARGIN_M)
                for T, s in held
            )
            if gap > WORKING_ARM_MARGIN_M and not inside:
                kept.append(d)
        return kept

    # -- what to start --------------------------------------------------------------------------
    def _next_task(self, attempts: dict[str, int], busy: set[str] = frozenset()):
        """The first robot (in the cell's order) not in `busy` with a released task. Tasks
        given up (a full area, a part let go of away from its source) or tried twice are left
        out of the plan, so that the robot goes on with its other tasks (their precedence
        successors included: the loop does not keep the rest of the job waiting for a part it
        gave up), except those a left-out task still holds (`_held_back`); tasks in progress
        stay in it (their robots are busy)."""
        out = set(self.given_up) | {t for t, n in attempts.items() if n >= 2}
        unseen_held = self._held_unseen(out)
        out |= unseen_held
        held = self._relations(self.book.objects)  # one relation for what is held and the plan
        out |= self._held_back(out, unseen_held, held)
        out |= {o.id for o in self.book.objects if o.search_gate_m is not None}  # lost, unfound
        keep = tuple(
            o for o in self.book.objects if o.id not in out or o.state == TaskState.IN_PROGRESS
        )
        book = replace(self.book, objects=keep)
        # with relations by id, the same merged relation (entries of tasks left out hold no
        # task of the plan); without, the plan resolves the table's rule on what it keeps
        plan = plan_tasks(book, self._capabilities(), self.table, policy=self.policy,
                          held_by=held if self.cell_relations else None)
        if plan.unassigned:
            # a task that no robot can do (tool, part and a drop-off slot in reach) fails with
            # the allocation's reason, and the job goes on without it: under the paper's
            # schedule it would hold every later class back ("left pending", measured on a
            # random cell whose module one robot reached and its slots another)
            for u in plan.unassigned:
                self.given_up[u.id] = u.reason
                self.failed.append({"id": u.id, "reason": u.reason})
                self._event("", "unassigned", f"{u.id}: {u.reason}")
            return self._next_task(attempts, busy)
        states = book.states()
        names = [r.name for r in self.cell.robots]
        if not self.concurrent:
            decisions = release(plan, states, policy=self.policy)
            for robot in names:
                dec = decisions.get(robot)
                if robot not in busy and dec is not None and dec.task_id is not None:
                    return dec.task_id, robot
            return None
        # under `concurrent`: among a robot's released tasks, first one whose part lies in no
        # other robot's reserved region, then one that other robots' tasks wait for (the
        # most of them first: it frees their work), then the list's order (distance cost)
        choices = released_tasks(plan, states, policy=self.policy)
        for robot in names:
            ids = choices.get(robot, ())
            if robot in busy or not ids:
                continue
            waiting = [d for other, ts in plan.plan.items() if other != robot for t in ts
                       if states.get(t.id) == TaskState.PENDING for d in t.depends_on]  # fmt: skip

            def key(k: int, ids=ids, robot=robot, waiting=waiting) -> tuple:
                taken = self._region_taken(robot, ids[k])
                return (taken, -waiting.count(ids[k]), k)

            return ids[min(range(len(ids)), key=key)], robot
        return None

    def _region_taken(self, robot: str, task_id: str) -> bool:
        """Whether the arm at the task's pick (pre-grasp, grasp) or at the next free slot of
        its drop-off meets another robot's reservation."""
        if self.workers is None or not self.reservations:
            return False
        T_pre, T_grasp = self._pick_poses(task_id, robot)
        regions = [("", [T_pre, T_grasp])]
        obj = self.book.get(task_id)
        size = self.extents.get(task_id, np.full(3, 0.05))
        free = self.slots.free(obj.label) if obj.label in self.slots.plans else []
        if free:
            regions.append(("", self._slot_poses(T_grasp, free[0], size)))
        part = (np.linalg.inv(T_grasp) @ np.asarray(obj.T_world_obj, float), size)
        mine = [v for what, poses in regions
                if (v := self._work_volume(robot, what, poses, part)) is not None]  # fmt: skip
        return bool(self._meeting(robot, mine))

    def _one_task(self, task_id: str, robot: str, where: np.ndarray):
        """A task, then the re-scan that judges it and the looks it calls for."""
        try:
            rec = self.do_task(task_id, robot)
        finally:
            if self.workers is not None:
                self._release_regions(robot)
        self._back_from_making_way()  # loop_motion: the scan looks from observation poses
        self.scan(at_destination=self._confirmed_at_destination())
        if rec.status == "done" and self.book.get(task_id).state == TaskState.PENDING:
            rec.status, rec.reason = "failed", "not confirmed at its destination"
            self.failed.append({"id": task_id, "reason": rec.reason})
        if rec.status == "failed" and rec.reason.startswith("nothing to grasp"):
            # partly seen: its pose is off; look again from elsewhere before the retry
            self.rescan_from_another_viewpoint(where, f"{task_id} ({rec.reason})")
        for o in self.book.objects:  # a lost part not found yet: look near where it was lost
            if o.search_gate_m is not None:
                self.rescan_from_another_viewpoint(o.position, f"{o.id} (lost on the way)",
                                                   aim=True)  # fmt: skip
        return rec

    def _start(self, task_id: str, robot: str, attempts: dict[str, int]):
        attempts[task_id] = attempts.get(task_id, 0) + 1
        self.progress(f"{robot}: {task_id} (t = {self.ex.t:.1f} s)")
        where = np.asarray(self.book.get(task_id).position, float).copy()
        return where

    def _run_tasks(self, max_tasks: int) -> None:
        """Every task, by the schedule: one at a time (`paper`), or each robot's own at once."""
        attempts: dict[str, int] = {}
        tasks = 0
        if not self.concurrent:
            while tasks < max_tasks:
                chosen = self._next_task(attempts)
                if chosen is None:
                    # nothing left to release: a part of the model not seen yet gets another
                    # viewpoint before it is given up (`loop_views`)
                    if self.rescan_for_missing():
                        continue
                    break
                tasks += 1
                where = self._start(*chosen, attempts)
                self._one_task(*chosen, where)
            return
        self.workers = CooperativeTasks(self.ex.step, lambda: self.ex.t)
        self.reservations = {}
        try:
            while True:
                while tasks < max_tasks:
                    chosen = self._next_task(attempts, busy=set(self.workers.active))
                    if chosen is None:
                        break
                    tasks += 1
                    where = self._start(*chosen, attempts)
                    self.workers.start(chosen[1], lambda c=chosen, w=where: self._one_task(*c, w))
                if self.workers.active:
                    self.workers.advance()
                    continue
                if tasks < max_tasks and self.rescan_for_missing():
                    continue
                break
        finally:
            self.workers = None
