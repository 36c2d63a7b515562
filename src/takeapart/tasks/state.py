"""The closed-loop task-state update: every known instance, its state and its history.

After each pick, place or interruption the paper re-scans the scene: an item removed from its
source and confirmed at its destination becomes `completed`; otherwise it stays `pending` or
goes back to the queue; completed items drop out and the rest is re-sorted from the refreshed
poses. A scan is only a list of detections without identities, so the book associates them
with the instances it knows, by pose:

- per class, a detection is matched to a known instance by the Hungarian method
  (`scipy.optimize.linear_sum_assignment`) on Euclidean distance, and only within a gate
  (`gate_m`, default 0.05 m: above the expected pose noise of depth fusion, about 1-2 cm,
  below half the spacing of neighbouring instances of one class; per-class overrides in
  `class_gate_m`). Pending instances are matched at their last pose; in-progress ones at their
  source and, when the start recorded one, at their destination; completed ones only at their
  destination (so a part lying in the bin is not planned again, while a part revealed under a
  removed one, at the old source, is new);
- an instance that was disturbed (a failed, interrupted or unconfirmed attempt may have moved
  it) and is not seen within the gate gets a second chance within `disturbed_gate_m` (0.3 m);
- a detection whose centre lies on the footprint of a pending instance left unmatched is a
  piece of it (an arm stood in front of a module: its partial box lay 5 cm off, and a second
  task for the one module held the first's pick): that instance is seen, its pose kept; so is
  a detection matched to a pending instance whose top face is smaller than the one seen of it
  before (`association.smaller_view`);
- a detection matched to nothing is a new instance with a fresh id (ids are never reused);
- an instance that a scan misses is kept (its `misses` counts the scans in a row) and is
  matched again when it reappears: none is forgotten;
- a completed instance never changes state again: none is done twice.

State machine (anything else raises `TaskStateError`)::

    pending --start--> in_progress --(scan: gone from source, at destination)--> completed
                       in_progress --fail / interrupt------------------------> pending
                       in_progress --finish, then a scan without confirmation-> pending

A missed detection of an in-progress instance never completes it: completion needs positive
evidence at the destination, either a detection within the gate of the destination pose given
to `start`, or the caller's confirmation (`update(..., at_destination=[id])`, e.g. from a
camera over the bin). While the robot is still working (no `finish`, `fail` or `interrupt`
yet) an unconfirmed instance stays in progress.

The book is a value: every method returns a new book.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field, replace
from types import MappingProxyType

import numpy as np

from takeapart.perception.detection import Detection
from takeapart.tasks.association import associate as _associate
from takeapart.tasks.association import on_footprints, smaller_view
from takeapart.tasks.lookup import LookupTable
from takeapart.tasks.objects import Skipped, Task, TaskState, position_order, split_detections

DEFAULT_GATE_M = 0.05
DEFAULT_DISTURBED_GATE_M = 0.3

_ALLOWED: frozenset[tuple[TaskState, TaskState]] = frozenset(
    {
        (TaskState.PENDING, TaskState.IN_PROGRESS),
        (TaskState.IN_PROGRESS, TaskState.PENDING),
        (TaskState.IN_PROGRESS, TaskState.COMPLETED),
    }
)


class TaskStateError(ValueError):
    """An operation that the state machine does not allow, or an unknown task id."""


@dataclass(frozen=True)
class Transition:
    """One state change: at which scan, from what, to what, why, and which robot."""

    scan: int
    from_state: TaskState
    to_state: TaskState
    reason: str
    robot: str | None = None


def _ro(T: np.ndarray | None) -> np.ndarray | None:
    if T is None:
        return None
    arr = np.array(T, dtype=np.float64, copy=True)
    if arr.shape != (4, 4) or not np.all(np.isfinite(arr)):
        raise ValueError(f"expected a finite 4x4 pose, got shape {arr.shape}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class TrackedObject:
    """One known instance and everything the loop learnt about it."""

    id: str
    label: str
    priority: int
    tool: str
    T_world_obj: np.ndarray
    state: TaskState = TaskState.PENDING
    robot: str | None = None
    T_world_dest: np.ndarray | None = None
    finished: bool = False
    disturbed: bool = False
    first_seen_scan: int = 0
    last_seen_scan: int = 0
    misses: int = 0
    history: tuple[Transition, ...] = ()
    #: the latest detected extent (length, width, height; metres), None until one is seen
    extent: tuple[float, float, float] | None = None
    #: a part known lost on the way (the gripper let go of it): matched again anywhere within
    #: this of where it was lost, until a scan finds it (None: the usual gates)
    search_gate_m: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "T_world_obj", _ro(self.T_world_obj))
        object.__setattr__(self, "T_world_dest", _ro(self.T_world_dest))

    @property
    def position(self) -> np.ndarray:
        return self.T_world_obj[:3, 3]

    def as_task(self) -> Task:
        return Task(self.id, self.label, self.priority, self.tool, self.T_world_obj, self.state)

    def _to(self, state: TaskState, scan: int, reason: str, **changes: object) -> TrackedObject:
        if (self.state, state) not in _ALLOWED:
            raise TaskStateError(
                f"task {self.id!r}: cannot go from {self.state} to {state} ({reason})"
            )
        robot = changes.get("robot", self.robot) if state == TaskState.IN_PROGRESS else self.robot
        tr = Transition(scan, self.state, state, reason, robot if isinstance(robot, str) else None)
        return replace(self, state=state, history=(*self.history, tr), **changes)


@dataclass(frozen=True)
class ScanReport:
    """What one `update` did."""

    scan: int
    matched: tuple[tuple[str, float], ...] = ()
    new: tuple[str, ...] = ()
    missed: tuple[str, ...] = ()
    completed: tuple[str, ...] = ()
    requeued: tuple[tuple[str, str], ...] = ()
    skipped: tuple[Skipped, ...] = ()


@dataclass(frozen=True, eq=False)
class TaskBook:
    """Every known instance with its state (see the module docstring)."""

    table: LookupTable
    objects: tuple[TrackedObject, ...] = ()
    scan: int = 0
    gate_m: float = DEFAULT_GATE_M
    class_gate_m: Mapping[str, float] = field(default_factory=dict)
    disturbed_gate_m: float = DEFAULT_DISTURBED_GATE_M
    last_report: ScanReport | None = None

    def __post_init__(self) -> None:
        if not (self.gate_m > 0 and np.isfinite(self.gate_m)):
            raise ValueError(f"gate_m must be a positive number of metres, got {self.gate_m!r}")
        if not (self.disturbed_gate_m >= 0 and np.isfinite(self.disturbed_gate_m)):
            raise ValueError(f"disturbed_gate_m must be >= 0, got {self.disturbed_gate_m!r}")
        gates = dict(self.class_gate_m)
        for label, g in gates.items():
            if not (g > 0 and np.isfinite(g)):
                raise ValueError(f"class_gate_m[{label!r}] must be positive, got {g!r}")
        object.__setattr__(self, "class_gate_m", MappingProxyType(gates))
        object.__setattr__(self, "objects", tuple(self.objects))
        ids = [o.id for o in self.objects]
        if len(set(ids)) != len(ids):
            raise ValueError("task ids in a book must be unique")

    # ----------------------------------------------------------------- construction
    @classmethod
    def empty(
        cls,
        table: LookupTable | None = None,
        *,
        gate_m: float = DEFAULT_GATE_M,
        class_gate_m: Mapping[str, float] | None = None,
        disturbed_gate_m: float = DEFAULT_DISTURBED_GATE_M,
    ) -> TaskBook:
        return cls(
            table if table is not None else LookupTable.default(),
            gate_m=gate_m,
            class_gate_m=dict(class_gate_m or {}),
            disturbed_gate_m=disturbed_gate_m,
        )

    @classmethod
    def from_detections(
        cls,
        detections: Sequence[Detection],
        table: LookupTable | None = None,
        *,
        strict: bool = False,
        gate_m: float = DEFAULT_GATE_M,
        class_gate_m: Mapping[str, float] | None = None,
        disturbed_gate_m: float = DEFAULT_DISTURBED_GATE_M,
    ) -> TaskBook:
        """A book after its first scan."""
        book = cls.empty(
            table, gate_m=gate_m, class_gate_m=class_gate_m, disturbed_gate_m=disturbed_gate_m
        )
        return book.update(detections, strict=strict)

    # ---------------------------------------------------------------------- queries
    def get(self, task_id: str) -> TrackedObject:
        for o in self.objects:
            if o.id == task_id:
                return o
        known = ", ".join(o.id for o in self.objects) or "none"
        raise TaskStateError(f"unknown task id {task_id!r} (known: {known})")

    def __contains__(self, task_id: object) -> bool:
        return any(o.id == task_id for o in self.objects)

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(o.id for o in self.objects)

    def states(self) -> dict[str, TaskState]:
        return {o.id: o.state for o in self.objects}

    def with_state(self, state: TaskState) -> tuple[TrackedObject, ...]:
        return tuple(o for o in self.objects if o.state == state)

    def tasks(self, state: TaskState | None = None) -> tuple[Task, ...]:
        return tuple(o.as_task() for o in self.objects if state is None or o.state == state)

    @property
    def all_completed(self) -> bool:
        return all(o.state == TaskState.COMPLETED for o in self.objects)

    def gate_for(self, label: str) -> float:
        return float(self.class_gate_m.get(label, self.gate_m))

    # ----------------------------------------------------------------- transitions
    def _replace_obj(self, obj: TrackedObject) -> TaskBook:
        return replace(self, objects=tuple(obj if o.id == obj.id else o for o in self.objects))

    def start(self, task_id: str, robot: str, T_world_dest: np.ndarray | None = None) -> TaskBook:
        """pending -> in_progress: `robot` begins the task; `T_world_dest` is where the part
        will be placed (used to confirm completion from a scan)."""
        o = self.get(task_id)
        if o.state != TaskState.PENDING:
            extra = f" by {o.robot!r}" if o.state == TaskState.IN_PROGRESS else ""
            raise TaskStateError(
                f"task {task_id!r} is {o.state}{extra}; only a pending task can start"
                + ("; a component is never done twice" if o.state == TaskState.COMPLETED else "")
            )
        if not isinstance(robot, str) or not robot:
            raise TaskStateError(f"task {task_id!r}: robot must be a non-empty name")
        new = o._to(TaskState.IN_PROGRESS, self.scan, f"started by {robot}", robot=robot,
                    T_world_dest=_ro(T_world_dest), finished=False)  # fmt: skip
        return self._replace_obj(new)

    def finish(self, task_id: str) -> TaskBook:
        """The robot reports the action done; the next scan confirms (completed) or not
        (back to pending). The state stays in_progress until then."""
        o = self.get(task_id)
        if o.state != TaskState.IN_PROGRESS:
            raise TaskStateError(
                f"task {task_id!r} is {o.state}; only an in_progress task can finish"
            )
        return self._replace_obj(replace(o, finished=True))

    def fail(
        self,
        task_id: str,
        reason: str = "failed",
        lost_at: np.ndarray | None = None,
        search_gate_m: float | None = None,
    ) -> TaskBook:
        """in_progress -> pending: the attempt failed; the task goes back to the queue. A part
        lost on the way (`lost_at`, where it was lost) is looked for by the next scans within
        `search_gate_m` of there (`TrackedObject.search_gate_m`)."""
        o = self.get(task_id)
        if o.state != TaskState.IN_PROGRESS:
            raise TaskStateError(
                f"task {task_id!r} is {o.state}; only an in_progress task can fail ({reason})"
            )
        changes: dict = {}
        if lost_at is not None:
            T = np.array(o.T_world_obj, float)
            T[:3, 3] = np.asarray(lost_at, float)
            changes = {"T_world_obj": T, "search_gate_m": search_gate_m}
        new = o._to(TaskState.PENDING, self.scan, reason, robot=None, T_world_dest=None,
                    finished=False, disturbed=True, **changes)  # fmt: skip
        return self._replace_obj(new)

    def interrupt(self, task_id: str, reason: str = "interrupted") -> TaskBook:
        """in_progress -> pending: the attempt was interrupted (e.g. a contact stop)."""
        return self.fail(task_id, reason)

    # ------------------------------------------------------------------ the scan
    def update(
        self,
        detections: Sequence[Detection],
        *,
        at_destination: Collection[str] = (),
        strict: bool = False,
    ) -> TaskBook:
        """Take in one scan (see the module docstring). `at_destination` lists in-progress
        ids that the caller confirms at their destination."""
        scan = self.scan + 1
        for tid in at_destination:
            o = self.get(tid)
            if o.state != TaskState.IN_PROGRESS:
                raise TaskStateError(
                    f"task {tid!r} is {o.state}; only an in_progress task can be confirmed at "
                    "its destination"
                )
        confirmed = set(at_destination)
        by_class, skipped = split_detections(detections, self.table, strict=strict)

        seen_src: dict[str, Detection] = {}
        seen_dst: set[str] = set()
        matched: list[tuple[str, float]] = []
        new_dets: dict[str, list[Detection]] = {}
        pieces: set[str] = set()  # pending instances seen in part (their pose kept)
        objs_by_label: dict[str, list[TrackedObject]] = {}
        for o in self.objects:
            objs_by_label.setdefault(o.label, []).append(o)
        pending = {o.id: o.extent for o in self.objects if o.state == TaskState.PENDING}

        for label, dets in by_class.items():
            anchors: list[tuple[str, str, np.ndarray]] = []
            for o in objs_by_label.get(label, []):
                if o.state in (TaskState.PENDING, TaskState.IN_PROGRESS):
                    anchors.append((o.id, "src", o.position))
                if o.state != TaskState.PENDING and o.T_world_dest is not None:
                    anchors.append((o.id, "dst", o.T_world_dest[:3, 3]))
            det_pos = np.array([np.asarray(d.T_world_obj, dtype=np.float64)[:3, 3] for d in dets])
            pairs = _associate([a[2] for a in anchors], det_pos, self.gate_for(label))
            used = set()
            for ai, di in pairs:
                oid, kind, _ = anchors[ai]
                used.add(di)
                dist = float(np.linalg.norm(anchors[ai][2] - det_pos[di]))
                if kind == "src" and smaller_view(dets[di].extent, pending.get(oid)):
                    pieces.add(oid)  # a piece of a pending one seen near its pose: pose kept
                elif kind == "src":
                    seen_src[oid] = dets[di]
                    matched.append((oid, dist))
                else:
                    seen_dst.add(oid)
            # second chance for disturbed instances missed at their source
            if self.disturbed_gate_m > 0:
                lost = [
                    o
                    for o in objs_by_label.get(label, [])
                    if o.disturbed and o.state == TaskState.PENDING and o.id not in seen_src
                ]
                free = [di for di in range(len(dets)) if di not in used]
                if lost and free:
                    pairs2 = _associate(
                        [o.position for o in lost], det_pos[free], self.disturbed_gate_m
                    )
                    for li, fi in pairs2:
                        di = free[fi]
                        used.add(di)
                        seen_src[lost[li].id] = dets[di]
                        matched.append(
                            (lost[li].id, float(np.linalg.norm(lost[li].position - det_pos[di])))
                        )
                # a part lost on the way: anywhere within its own search gate
                far = [o for o in lost if o.search_gate_m and o.id not in seen_src]
                free = [di for di in range(len(dets)) if di not in used]
                for o in sorted(far, key=lambda o: o.id):
                    near = _associate([o.position], det_pos[free], float(o.search_gate_m))
                    if near:
                        di = free.pop(near[0][1])
                        used.add(di)
                        seen_src[o.id] = dets[di]
                        matched.append((o.id, float(np.linalg.norm(o.position - det_pos[di]))))
            part = [o for o in objs_by_label.get(label, [])
                    if o.state == TaskState.PENDING and o.id not in seen_src]  # fmt: skip
            free = [di for di in range(len(dets)) if di not in used]
            for oi, fi in on_footprints([(o.T_world_obj, o.extent) for o in part], det_pos[free]):
                used.add(free[fi])
                pieces.add(part[oi].id)
            rest = [dets[di] for di in range(len(dets)) if di not in used]
            if rest:
                new_dets[label] = rest

        updated: list[TrackedObject] = []
        missed: list[str] = []
        completed: list[str] = []
        requeued: list[tuple[str, str]] = []
        for o in self.objects:
            det = seen_src.get(o.id)
            if o.state == TaskState.COMPLETED:
                if o.id in seen_dst:
                    o = replace(o, last_seen_scan=scan)
                updated.append(o)
                continue
            if det is not None:
                o = replace(
                    o,
                    T_world_obj=det.T_world_obj,
                    last_seen_scan=scan,
                    misses=0,
                    disturbed=False,
                    extent=_extent(det, o.extent),
                    search_gate_m=None,
                )
            elif o.id in pieces or (o.state == TaskState.IN_PROGRESS and o.id in seen_dst):
                o = replace(o, last_seen_scan=scan, misses=0)
            else:
                o = replace(o, misses=o.misses + 1)
                missed.append(o.id)
            if o.state == TaskState.IN_PROGRESS:
                at_dst = o.id in seen_dst or o.id in confirmed
                if det is None and at_dst:
                    o = o._to(
                        TaskState.COMPLETED,
                        scan,
                        "removed from its source and confirmed at its destination",
                        finished=False,
                    )
                    completed.append(o.id)
                elif o.finished:
                    reason = (
                        "still at its source after the attempt"
                        if det is not None
                        else "not confirmed at its destination"
                    )
                    o = o._to(
                        TaskState.PENDING,
                        scan,
                        reason,
                        robot=None,
                        T_world_dest=None,
                        finished=False,
                        disturbed=det is None,
                    )
                    requeued.append((o.id, reason))
            updated.append(o)

        # new instances, numbered after the largest id of their class
        new_ids: list[str] = []
        for label in self.table.labels:
            dets = new_dets.get(label)
            if not dets:
                continue
            row = self.table.row(label)
            nxt = 1 + max((_number(o.id) for o in self.objects if o.label == label), default=0)
            order = position_order([np.asarray(d.T_world_obj)[:3, 3] for d in dets])
            for k, idx in enumerate(order):
                tid = f"{label}_{nxt + k}"
                updated.append(
                    TrackedObject(
                        tid,
                        label,
                        row.priority,
                        row.tool,
                        dets[idx].T_world_obj,
                        first_seen_scan=scan,
                        last_seen_scan=scan,
                        extent=_extent(dets[idx], None),
                    )
                )
                new_ids.append(tid)

        report = ScanReport(
            scan=scan,
            matched=tuple(matched),
            new=tuple(new_ids),
            missed=tuple(missed),
            completed=tuple(completed),
            requeued=tuple(requeued),
            skipped=tuple(skipped),
        )
        return replace(self, objects=tuple(updated), scan=scan, last_report=report)


def _extent(
    det: Detection, previous: tuple[float, float, float] | None
) -> tuple[float, float, float] | None:
    """A detection's extent when it has a usable one, else what was known before."""
    e = getattr(det, "extent", None)
    if e is None:
        return previous
    arr = np.asarray(e, dtype=float).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        return previous
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def _number(task_id: str) -> int:
    _, _, num = task_id.rpartition("_")
    return int(num) if num.isdigit() else 0
