"""The task planner's one entry point: detections (or the closed-loop book) in, T = {T_j} out.

`plan_tasks` runs the paper's four stages on the current scene state:

1. the object representation (`objects.py`; from a `TaskBook`, only what is not completed),
2. priority sorting from the lookup table (`sorting.py`),
3. tool-based assignment to the robots (`allocation.py`),
4. distance-cost ordering of each robot's list from its end effector (`ordering.py`),

and records, for each planned task, the uncompleted tasks it depends on under the release
policy (`release.py`). `TaskPlan.to_dict()` is the JSON of `takeapart tasks --json`
(shared/DESIGN.md): `plan` (robot -> ordered `id`, `label`, `priority`, `tool`, `cost_m`, plus
`robot`, `position`, `depends_on`), `unassigned` (`id`, `reason`, ...), and further `skipped`,
`in_progress`, `completed`, `blocked`, `cost_m`, `release`, `robots`.

`cost_m` is the length of the task's leg: from the previous target of the same robot, or from
its end effector for the first task.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from takeapart.perception.detection import Detection
from takeapart.tasks.allocation import RobotCapability, Unassigned, allocate, check_robots
from takeapart.tasks.allocation_time import allocate_by_time
from takeapart.tasks.lookup import LookupTable
from takeapart.tasks.objects import Skipped, Task, TaskState, unknown_class_reason
from takeapart.tasks.ordering import DEFAULT_EXACT_MAX, order_tasks
from takeapart.tasks.policy import Concurrency, ReleasePolicy
from takeapart.tasks.precedence import held_by_relations, relations_dict
from takeapart.tasks.release import ReleaseDecision, TaskRef, dependencies, release
from takeapart.tasks.sorting import priority_sort
from takeapart.tasks.state import TaskBook


def _xyz(p: Any) -> tuple[float, float, float]:
    return (float(p[0]), float(p[1]), float(p[2]))


@dataclass(frozen=True)
class PlannedTask:
    """One entry of a robot's ordered list."""

    id: str
    label: str
    priority: int
    tool: str
    robot: str
    cost_m: float
    position: tuple[float, float, float]
    depends_on: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "label": self.label,
            "priority": self.priority,
            "tool": self.tool,
            "cost_m": self.cost_m,
            "robot": self.robot,
            "position": list(self.position),
            "depends_on": list(self.depends_on),
        }


@dataclass(frozen=True)
class InProgressTask:
    id: str
    label: str
    priority: int
    tool: str
    robot: str | None

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "label": self.label,
            "priority": self.priority,
            "tool": self.tool,
            "robot": self.robot,
        }


@dataclass(frozen=True)
class TaskPlan:
    """T = {T_1, ..., T_m}: per robot (in the robots' order) its ordered tasks, plus what could
    not be planned and why."""

    plan: Mapping[str, tuple[PlannedTask, ...]]
    unassigned: tuple[Unassigned, ...]
    table: LookupTable
    policy: ReleasePolicy
    skipped: tuple[Skipped, ...] = ()
    in_progress: tuple[InProgressTask, ...] = ()
    completed: tuple[str, ...] = ()
    robots: tuple[RobotCapability, ...] = field(default=())
    #: object-level precedence resolved on this scan's instances (`precedence.py`):
    #: id -> ids of the instances that hold it; None: not resolved (class-level `after` only)
    held_by: Mapping[str, frozenset[str]] | None = None

    def order(self, robot: str) -> tuple[str, ...]:
        return tuple(t.id for t in self.plan[robot])

    def cost_m(self, robot: str) -> float:
        return float(sum(t.cost_m for t in self.plan[robot]))

    @property
    def planned_ids(self) -> tuple[str, ...]:
        return tuple(t.id for ts in self.plan.values() for t in ts)

    def blocked(self) -> dict[str, tuple[str, ...]]:
        """Planned tasks that can never be released because they depend, directly or through
        other planned tasks, on an unassigned task: id -> the unassigned ids behind it."""
        unassigned = {u.id for u in self.unassigned}
        behind: dict[str, frozenset[str]] = {u: frozenset({u}) for u in unassigned}
        tasks = [t for ts in self.plan.values() for t in ts]
        changed = True
        while changed:
            changed = False
            for t in tasks:
                acc = frozenset().union(*(behind.get(d, frozenset()) for d in t.depends_on))
                if acc and acc != behind.get(t.id):
                    behind[t.id] = acc
                    changed = True
        return {t.id: tuple(sorted(behind[t.id])) for t in tasks if t.id in behind}

    def release(self, states: Mapping[str, TaskState] | None = None) -> dict[str, ReleaseDecision]:
        """Which robot may start what now (see `release.release`)."""
        return release(self, states)

    def to_dict(self) -> dict[str, Any]:
        blocked = self.blocked()
        return {
            "plan": {robot: [t.to_dict() for t in ts] for robot, ts in self.plan.items()},
            "unassigned": [u.to_dict() for u in self.unassigned],
            "skipped": [s.to_dict() for s in self.skipped],
            "in_progress": [p.to_dict() for p in self.in_progress],
            "completed": list(self.completed),
            "blocked": [{"id": k, "waits_for": list(v)} for k, v in blocked.items()],
            "cost_m": {robot: self.cost_m(robot) for robot in self.plan},
            "release": self.policy.to_dict(),
            "held_by": relations_dict(self.held_by or {}),
            "robots": [
                {
                    "name": r.name,
                    "tools": sorted(r.tools),
                    "ee_position": [float(v) for v in r.ee_position],
                }
                for r in self.robots
            ],
        }


def plan_tasks(
    source: Sequence[Detection] | TaskBook,
    robots: Sequence[RobotCapability],
    table: LookupTable | None = None,
    *,
    policy: ReleasePolicy | None = None,
    strict: bool = False,
    exact_max: int = DEFAULT_EXACT_MAX,
    held_by: Mapping[str, frozenset[str]] | None = None,
) -> TaskPlan:
    """Plan the remaining disassembly for `robots`.

    `source` is one scan's detections (ids assigned afresh) or the closed-loop `TaskBook`
    (its ids; completed tasks dropped, in-progress ones listed but not planned again).
    `table` defaults to the book's table or the default table; `policy` to the table's
    `release` section. `strict=True` makes a detected class absent from the table an error
    instead of a `skipped` entry. `exact_max` is the largest priority level ordered exactly.
    `held_by` is the object-level relation to plan with (id -> ids holding it), where the
    caller has resolved more than the table's own rule (the cell's relations by id:
    `tasks.cell_precedence`); by default the table's `held_by` on the source's instances.
    """
    check_robots(robots)
    if isinstance(source, TaskBook):
        book = source
        table = table if table is not None else book.table
    else:
        table = table if table is not None else LookupTable.default()
        book = TaskBook.from_detections(source, table, strict=strict)
    policy = policy if policy is not None else table.release

    skipped: list[Skipped] = list(book.last_report.skipped) if book.last_report else []
    pending: list[Task] = []
    in_progress: list[InProgressTask] = []
    completed: list[str] = []
    for o in book.objects:
        if o.state == TaskState.COMPLETED:
            completed.append(o.id)
            continue
        if o.label not in table:
            skipped.append(
                Skipped(
                    o.label,
                    unknown_class_reason(o.label, table),
                    _xyz(o.position),
                    None,
                )
            )
            continue
        row = table.row(o.label)
        if o.state == TaskState.IN_PROGRESS:
            in_progress.append(InProgressTask(o.id, o.label, row.priority, row.tool, o.robot))
        else:
            pending.append(Task(o.id, o.label, row.priority, row.tool, o.T_world_obj))

    held = held_by if held_by is not None else held_by_relations(book.objects, table)
    # robots at work at once: the earliest estimated finish (`allocation_time`); one at a
    # time: the paper's distance cost
    by_time = policy.concurrency == Concurrency.CONCURRENT
    alloc = (allocate_by_time if by_time else allocate)(priority_sort(pending), robots)
    ordered: dict[str, list[tuple[Task, float]]] = {}
    for r in robots:
        ordered[r.name] = list(order_tasks(alloc.assigned[r.name], r.ee_position, table, exact_max))

    refs = [TaskRef(t.id, t.label, t.priority, name) for name, ts in ordered.items() for t, _ in ts]
    refs += [TaskRef(u.id, u.label, u.priority, None) for u in alloc.unassigned]
    refs += [
        TaskRef(p.id, p.label, p.priority, p.robot, TaskState.IN_PROGRESS) for p in in_progress
    ]
    ref_by_id = {r.id: r for r in refs}
    plan: dict[str, tuple[PlannedTask, ...]] = {}
    for name, ts in ordered.items():
        plan[name] = tuple(
            PlannedTask(
                id=t.id,
                label=t.label,
                priority=t.priority,
                tool=t.tool,
                robot=name,
                cost_m=float(cost),
                position=_xyz(t.position),
                depends_on=dependencies(
                    ref_by_id[t.id],
                    refs,
                    table,
                    priority_gates=policy.priority_gates,
                    held_by=held,
                    list_order=policy.list_order,
                ),
            )
            for t, cost in ts
        )
    return TaskPlan(
        plan=plan,
        unassigned=alloc.unassigned,
        table=table,
        policy=policy,
        skipped=tuple(skipped),
        in_progress=tuple(in_progress),
        completed=tuple(completed),
        robots=tuple(robots),
        held_by=held,
    )
