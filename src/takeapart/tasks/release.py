"""Part 7: when may a robot start a task?

A plan gives each robot an ordered list, but with several robots at work a task may depend on
a task in another robot's list (the battery module after the screws). The release rule: a
robot may start a task only when every task it depends on is completed; otherwise it waits or
takes a later task of its own list that is released.

Task t (class c) of robot r depends on every task u, of any robot or of none, that is not
completed and

- holds t by the table's object-level `held_by` rule of c (`precedence.py`: the screws of this
  module, the busbar joining it to its neighbour), or
- has a class in the `after` closure of c (explicit precedence; a class that c's row also names
  in `held_by` gates through the instance rule above instead, once the plan has resolved it), or
- is in r's own list with a smaller priority number (the priority order within one list,
  under the policy's `list_order`), or
- has a smaller priority number at all, when the policy's `priority_gates` is on.

Precedence in the table never contradicts priority (see `lookup.py`), so this relation is
acyclic and the lowest pending task is always released: no deadlock, except behind a task
that no robot can do (the plan reports those as `blocked`).

`ReleasePolicy.concurrency` then says how many robots work at once: `sequential` (the paper:
one task in progress in the whole cell, the next one the earliest released in (priority,
planned order, robot order)) or `concurrent` (every idle robot starts its first released task).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from takeapart.tasks.lookup import LookupTable
from takeapart.tasks.objects import TaskState
from takeapart.tasks.policy import Concurrency, ReleasePolicy
from takeapart.tasks.sorting import id_sort_key

if TYPE_CHECKING:
    from takeapart.tasks.planner import TaskPlan


@dataclass(frozen=True)
class TaskRef:
    """What the release rule needs to know about a task."""

    id: str
    label: str
    priority: int
    robot: str | None
    state: TaskState = TaskState.PENDING


@dataclass(frozen=True)
class ReleaseDecision:
    """For one robot: the task it may start now (None: it waits), what it waits for, why."""

    robot: str
    task_id: str | None
    waiting_for: tuple[str, ...] = ()
    reason: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "robot": self.robot,
            "task_id": self.task_id,
            "waiting_for": list(self.waiting_for),
            "reason": self.reason,
        }


def dependencies(
    task: TaskRef,
    universe: Iterable[TaskRef],
    table: LookupTable,
    *,
    priority_gates: bool,
    held_by: Mapping[str, frozenset[str]] | None = None,
    list_order: bool = True,
) -> tuple[str, ...]:
    """Ids of the uncompleted tasks in `universe` that `task` depends on (module docstring).
    `held_by` is the resolved object-level relation (id -> ids holding it); None keeps the
    class-level reading of `after` for every class."""
    closure = (
        table.predecessors(
            task.label, priority_gates=priority_gates, object_level=held_by is not None
        )
        if task.label in table
        else frozenset()
    )
    holders = held_by.get(task.id, frozenset()) if held_by is not None else frozenset()
    out = []
    for u in universe:
        if u.id == task.id or u.state == TaskState.COMPLETED:
            continue
        same_list = list_order and task.robot is not None and u.robot == task.robot
        if (
            u.label in closure
            or u.id in holders
            or (same_list and u.priority < task.priority)
            or (priority_gates and u.priority < task.priority)
        ):
            out.append(u)
    out.sort(key=lambda u: (u.priority, id_sort_key(u.id)))
    return tuple(u.id for u in out)


def plan_refs(plan: TaskPlan, states: Mapping[str, TaskState] | None = None) -> list[TaskRef]:
    """Every task the plan knows (planned, unassigned, in progress), with states from
    `states` where given and otherwise the plan's snapshot."""
    st = dict(states or {})
    refs = []
    for robot, tasks in plan.plan.items():
        for t in tasks:
            refs.append(TaskRef(t.id, t.label, t.priority, robot, st.get(t.id, TaskState.PENDING)))
    for u in plan.unassigned:
        refs.append(TaskRef(u.id, u.label, u.priority, None, st.get(u.id, TaskState.PENDING)))
    for p in plan.in_progress:
        refs.append(
            TaskRef(p.id, p.label, p.priority, p.robot, st.get(p.id, TaskState.IN_PROGRESS))
        )
    return refs


def release(
    plan: TaskPlan,
    states: Mapping[str, TaskState] | None = None,
    *,
    policy: ReleasePolicy | None = None,
) -> dict[str, ReleaseDecision]:
    """The release decision for every robot of `plan` (in the plan's robot order).

    `states` overrides the plan's snapshot for the ids it names (e.g. a task the loop has
    started or completed since the plan was made); `policy` defaults to the plan's.
    """
    policy = policy or plan.policy
    table = plan.table
    refs = plan_refs(plan, states)
    by_id = {r.id: r for r in refs}
    robots = list(plan.plan)
    busy: dict[str, str] = {}
    for r in refs:
        if r.state == TaskState.IN_PROGRESS and r.robot is not None:
            busy.setdefault(r.robot, r.id)

    first_released: dict[str, tuple[int, int, str]] = {}
    waiting: dict[str, tuple[str, ...]] = {}
    for robot in robots:
        if robot in busy:
            continue
        pending = [by_id[t.id] for t in plan.plan[robot] if by_id[t.id].state == TaskState.PENDING]
        for k, ref in enumerate(pending):
            deps = dependencies(
                ref, refs, table, priority_gates=policy.priority_gates, held_by=plan.held_by,
                list_order=policy.list_order,
            )
            if not deps:
                first_released[robot] = (ref.priority, k, ref.id)
                break
            if k == 0:
                waiting[robot] = deps

    out: dict[str, ReleaseDecision] = {}
    if policy.concurrency == Concurrency.SEQUENTIAL and busy:
        running = ", ".join(f"{tid} ({r})" for r, tid in busy.items())
        for robot in robots:
            if robot in busy:
                out[robot] = ReleaseDecision(
                    robot, None, (busy[robot],), f"busy with {busy[robot]}"
                )
            else:
                out[robot] = ReleaseDecision(
                    robot,
                    None,
                    tuple(busy.values()),
                    f"sequential: waits until {running} is done",
                )
        return out

    chosen: str | None = None
    if policy.concurrency == Concurrency.SEQUENTIAL and first_released:
        chosen = min(first_released, key=lambda r: (*first_released[r][:2], robots.index(r)))

    for robot in robots:
        if robot in busy:
            out[robot] = ReleaseDecision(robot, None, (busy[robot],), f"busy with {busy[robot]}")
        elif robot in first_released and (chosen is None or chosen == robot):
            tid = first_released[robot][2]
            out[robot] = ReleaseDecision(robot, tid, (), f"released: {tid}")
        elif robot in first_released and chosen is not None:
            first = first_released[chosen][2]
            out[robot] = ReleaseDecision(
                robot, None, (first,), f"sequential: {chosen} goes first with {first}"
            )
        elif robot in waiting:
            deps = waiting[robot]
            out[robot] = ReleaseDecision(robot, None, deps, "waits for " + ", ".join(deps))
        else:
            out[robot] = ReleaseDecision(robot, None, (), "nothing left to do")
    return out


def released_tasks(
    plan: TaskPlan,
    states: Mapping[str, TaskState] | None = None,
    *,
    policy: ReleasePolicy | None = None,
) -> dict[str, tuple[str, ...]]:
    """Every task each idle robot may start now, in its list's order (the robots of `plan`
    in its order; a busy robot gets none): the choices among which `release` takes the first
    and a caller may choose otherwise (a concurrent loop passing over a task whose place
    another robot works at). The sequential rule (one task in the cell) is the caller's."""
    policy = policy or plan.policy
    refs = plan_refs(plan, states)
    by_id = {r.id: r for r in refs}
    busy = {r.robot for r in refs if r.state == TaskState.IN_PROGRESS and r.robot is not None}
    out: dict[str, tuple[str, ...]] = {}
    for robot, tasks in plan.plan.items():
        if robot in busy:
            out[robot] = ()
            continue
        out[robot] = tuple(
            t.id
            for t in tasks
            if by_id[t.id].state == TaskState.PENDING
            and not dependencies(
                by_id[t.id], refs, plan.table, priority_gates=policy.priority_gates,
                held_by=plan.held_by, list_order=policy.list_order,
            )
        )  # fmt: skip
    return out
