"""Stage 1: from detections to the object representation and instance-level tasks.

The paper represents each detected component class as o_i = (label_i, n, x_i, u_i, s_i)
(eq. 2): its label, the number n of detected instances, their poses x_i1..x_in in SE(3), the
required tool u_i and the completion state s_i. Robots act on single instances, so the task
layer works with one `Task` per instance (stable id such as `leaf_cell_2`, its own pose and
state) and `ComponentClass` groups them back into the paper's o_i.

Ids are assigned per class in the order of the instances' positions (x, then y, then z, in the
world frame), numbered from 1, so they do not depend on the order in which the detector
listed them. Later scans never reuse an id (see `state.TaskBook`).

A detection whose class is not in the lookup table is reported in `skipped` with a reason
and left out (or, with `strict=True`, stops with a `UserError`); a detection with a malformed
pose is skipped the same way. Neither is ever a crash.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import Any

import numpy as np

from takeapart.errors import UserError
from takeapart.perception.detection import Detection
from takeapart.tasks.lookup import LookupTable


class TaskState(StrEnum):
    """The completion state s_i of eq. 2."""

    PENDING = "pending"
    IN_PROGRESS = "in_progress"
    COMPLETED = "completed"


def _frozen_pose(T: Any) -> np.ndarray:
    arr = np.array(T, dtype=np.float64, copy=True)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Task:
    """One component instance to be removed: the unit that is allocated, ordered and tracked.

    `T_world_obj` is its latest estimated pose (4x4, world frame, read-only copy).
    """

    id: str
    label: str
    priority: int
    tool: str
    T_world_obj: np.ndarray
    state: TaskState = TaskState.PENDING

    def __post_init__(self) -> None:
        object.__setattr__(self, "T_world_obj", _frozen_pose(self.T_world_obj))
        object.__setattr__(self, "state", TaskState(self.state))

    @property
    def position(self) -> np.ndarray:
        return self.T_world_obj[:3, 3]

    def with_state(self, state: TaskState) -> Task:
        return replace(self, state=state)

    def with_pose(self, T_world_obj: np.ndarray) -> Task:
        return replace(self, T_world_obj=T_world_obj)

    def __repr__(self) -> str:
        p = ", ".join(f"{v:.3f}" for v in self.position)
        return f"Task({self.id!r}, prio={self.priority}, tool={self.tool!r}, [{p}], {self.state})"


@dataclass(frozen=True)
class Skipped:
    """A detection the task layer left out, and why."""

    label: str
    reason: str
    position: tuple[float, float, float] | None = None
    index: int | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "label": self.label,
            "reason": self.reason,
            "position": None if self.position is None else list(self.position),
        }


@dataclass(frozen=True)
class ComponentClass:
    """The paper's o_i = (label, n, x_i, u_i, s_i) (eq. 2) for one class.

    `state` aggregates the instances: completed when all are, in_progress when any is,
    otherwise pending.
    """

    label: str
    priority: int
    tool: str
    instances: tuple[Task, ...]

    @property
    def n(self) -> int:
        return len(self.instances)

    @property
    def poses(self) -> tuple[np.ndarray, ...]:
        return tuple(t.T_world_obj for t in self.instances)

    @property
    def state(self) -> TaskState:
        states = {t.state for t in self.instances}
        if states and states == {TaskState.COMPLETED}:
            return TaskState.COMPLETED
        if TaskState.IN_PROGRESS in states:
            return TaskState.IN_PROGRESS
        return TaskState.PENDING


@dataclass(frozen=True)
class SceneTasks:
    """The result of Stage 1 on one scan: the tasks and the detections left out."""

    tasks: tuple[Task, ...]
    skipped: tuple[Skipped, ...] = field(default=())

    def classes(self) -> tuple[ComponentClass, ...]:
        return group_by_class(self.tasks)


def detection_problem(det: Any) -> str | None:
    """Why a detection cannot become a task (its pose), or None when it is usable."""
    T = getattr(det, "T_world_obj", None)
    try:
        arr = np.asarray(T, dtype=np.float64)
    except (TypeError, ValueError):
        return "pose is not a numeric 4x4 matrix"
    if arr.shape != (4, 4):
        return f"pose has shape {arr.shape}, expected (4, 4)"
    if not np.all(np.isfinite(arr)):
        return "pose has non-finite entries"
    return None


def _position_or_none(det: Any) -> tuple[float, float, float] | None:
    try:
        arr = np.asarray(det.T_world_obj, dtype=np.float64)
        if arr.shape == (4, 4) and np.all(np.isfinite(arr[:3, 3])):
            return (float(arr[0, 3]), float(arr[1, 3]), float(arr[2, 3]))
    except (TypeError, ValueError, AttributeError):
        pass
    return None


def position_order(positions: Sequence[np.ndarray]) -> list[int]:
    """Indices of `positions` sorted by (x, y, z) rounded to a micrometre, ties by index."""
    keys = [
        (tuple(np.round(np.asarray(p, dtype=np.float64), 6).tolist()), i)
        for i, p in enumerate(positions)
    ]
    return [i for _, i in sorted(keys)]


def unknown_class_reason(label: str, table: LookupTable) -> str:
    return (
        f"class {label!r} is not in the lookup table {table.source} "
        f"(known: {', '.join(table.labels)}); add a row to plan it"
    )


def split_detections(
    detections: Sequence[Detection], table: LookupTable, *, strict: bool = False
) -> tuple[dict[str, list[Detection]], list[Skipped]]:
    """Group usable detections by class (in input order) and collect the skipped ones."""
    by_class: dict[str, list[Detection]] = {}
    skipped: list[Skipped] = []
    for i, det in enumerate(detections):
        label = getattr(det, "label", None)
        if not isinstance(label, str):
            skipped.append(Skipped(str(label), "label is not a string", None, i))
            continue
        if label not in table:
            if strict:
                raise UserError(f"detection {i}: {unknown_class_reason(label, table)}")
            skipped.append(
                Skipped(label, unknown_class_reason(label, table), _position_or_none(det), i)
            )
            continue
        problem = detection_problem(det)
        if problem is not None:
            skipped.append(Skipped(label, problem, _position_or_none(det), i))
            continue
        by_class.setdefault(label, []).append(det)
    return by_class, skipped


def build_tasks(
    detections: Sequence[Detection],
    table: LookupTable,
    *,
    strict: bool = False,
    next_number: Mapping[str, int] | None = None,
) -> SceneTasks:
    """Stage 1: one pending `Task` per usable detection, with priority and tool from `table`.

    `next_number` gives, per class, the first instance number to use (default 1); the
    closed-loop book uses it so new instances never reuse an id.
    """
    by_class, skipped = split_detections(detections, table, strict=strict)
    tasks: list[Task] = []
    for label in table.labels:
        dets = by_class.get(label, [])
        start = 1 if next_number is None else int(next_number.get(label, 1))
        row = table.row(label)
        order = position_order([np.asarray(d.T_world_obj, dtype=np.float64)[:3, 3] for d in dets])
        for k, idx in enumerate(order):
            tasks.append(
                Task(
                    id=f"{label}_{start + k}",
                    label=label,
                    priority=row.priority,
                    tool=row.tool,
                    T_world_obj=dets[idx].T_world_obj,
                )
            )
    return SceneTasks(tuple(tasks), tuple(skipped))


def group_by_class(tasks: Sequence[Task]) -> tuple[ComponentClass, ...]:
    """Eq. 2: the tasks grouped into one `ComponentClass` per label, by (priority, label)."""
    groups: dict[str, list[Task]] = {}
    for t in tasks:
        groups.setdefault(t.label, []).append(t)
    out = [
        ComponentClass(label, ts[0].priority, ts[0].tool, tuple(ts)) for label, ts in groups.items()
    ]
    return tuple(sorted(out, key=lambda c: (c.priority, c.label)))
