"""Stage 3: tool-based assignment of tasks to robots (eq. 4).

The paper partitions the prioritised list by tool: O'_j = {o_i in O' | u_i in U_j}. With the
paper's two arms the tool sets are disjoint (vacuum gripper vs three-finger gripper), so the
partition is unique. This module does the same for any number of robots, and also decides the
cases the paper leaves open:

- a robot may be given a task only if it carries the task's tool AND reaches both the part
  (`Task.position`) and its class's drop-off centre (`RobotCapability.places`), by its
  optional reach predicate (`RobotCapability.reaches`: the task layer knows no kinematics;
  the loop builds the predicate from each robot's analytic IK). A robot without a predicate
  reaches everything;
- a task that no robot can do is `unassigned`, with a reason naming the tool and the robots'
  tool sets, or the robots with the tool and what each of them cannot reach;
- a task that several robots can do goes to the robot that would reach it with the least
  accumulated travel (a greedy earliest-arrival rule, with travel distance standing in for
  time; see `allocate`). This prefers the nearer robot but hands work to the other one once the
  first has accumulated more travel, so the load is balanced by distance rather than by count.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from takeapart.tasks.objects import Task
from takeapart.tasks.sorting import priority_levels


@dataclass(frozen=True, eq=False)
class RobotCapability:
    """What the task layer knows about a robot: its name, the tools it can use, where its
    end effector is now (world frame, metres) and, optionally, which world points it reaches
    (`reaches(point) -> bool`; None: every point), where it would set each class's parts
    down (`places`: label -> drop-off centre, world; a class not there is checked at the
    part only), whether it can set a class's parts down at all (`sets_down(label) -> bool`,
    the loop's: a free slot of the class's area that it reaches; it then decides the
    drop-off instead of `places`, which only place the trip's estimate) and, for
    the allocation of robots at work at once (`allocation_time`), how long until it is free
    (`busy_s`)."""

    name: str
    tools: frozenset[str]
    ee_position: np.ndarray
    reaches: Callable[[np.ndarray], bool] | None = None
    places: Mapping[str, np.ndarray] | None = None
    busy_s: float = 0.0  # how long until it is free (the rest of its task now), estimated
    sets_down: Callable[[str], bool] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"robot name must be a non-empty string, got {self.name!r}")
        if isinstance(self.tools, str):
            raise ValueError(f"robot {self.name!r}: tools must be a set of names, not a string")
        object.__setattr__(self, "tools", frozenset(self.tools))
        p = np.array(self.ee_position, dtype=np.float64, copy=True).reshape(-1)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(
                f"robot {self.name!r}: ee_position must be 3 finite numbers, "
                f"got {self.ee_position!r}"
            )
        p.setflags(write=False)
        object.__setattr__(self, "ee_position", p)

    @classmethod
    def from_pose(
        cls,
        name: str,
        tools: Collection[str],
        T_world_ee: np.ndarray,
        reaches: Callable[[np.ndarray], bool] | None = None,
        places: Mapping[str, np.ndarray] | None = None,
        busy_s: float = 0.0,
        sets_down: Callable[[str], bool] | None = None,
    ) -> RobotCapability:
        """From the end effector's pose (4x4, world frame)."""
        T = np.asarray(T_world_ee, dtype=np.float64)
        if T.shape != (4, 4):
            raise ValueError(f"robot {name!r}: T_world_ee must be 4x4, got shape {T.shape}")
        return cls(name, frozenset(tools), T[:3, 3], reaches, places, busy_s, sets_down)

    def unreached(self, task: Task) -> list[str]:
        """What of the task this robot cannot reach: "part", "drop-off" (empty: all)."""
        out = []
        reaches = self.reaches if self.reaches is not None else (lambda p: True)
        if not reaches(task.position):
            out.append("part")
        # the drop-off: `sets_down` where given (the free slots), else the area's centre
        place = None if self.places is None else self.places.get(task.label)
        if self.sets_down is not None:
            if not self.sets_down(task.label):
                out.append("drop-off")
        elif place is not None and not reaches(np.asarray(place, dtype=np.float64)):
            out.append("drop-off")
        return out

    def can_do(self, task: Task) -> bool:
        return task.tool in self.tools and not self.unreached(task)

    def __repr__(self) -> str:
        p = ", ".join(f"{v:.3f}" for v in self.ee_position)
        return f"RobotCapability({self.name!r}, {sorted(self.tools)}, [{p}])"


@dataclass(frozen=True)
class Unassigned:
    """A task that no robot can do, and why."""

    id: str
    label: str
    priority: int
    tool: str
    reason: str

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "label": self.label,
            "priority": self.priority,
            "tool": self.tool,
            "reason": self.reason,
        }


@dataclass(frozen=True)
class Allocation:
    """Stage 3's result: per robot (in the robots' order) the tasks it got, in priority order
    (not yet distance-ordered), and the unassignable tasks."""

    assigned: Mapping[str, tuple[Task, ...]]
    unassigned: tuple[Unassigned, ...] = field(default=())

    def robot_of(self, task_id: str) -> str | None:
        for name, tasks in self.assigned.items():
            if any(t.id == task_id for t in tasks):
                return name
        return None


def check_robots(robots: Sequence[RobotCapability]) -> None:
    names = [r.name for r in robots]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise ValueError(f"robot names must be unique; repeated: {dupes}")


def unassignable_reason(task: Task, robots: Sequence[RobotCapability]) -> str:
    if not robots:
        return f"needs tool {task.tool!r} but there are no robots"
    with_tool = [r for r in robots if task.tool in r.tools]
    if not with_tool:
        sets = "; ".join(f"{r.name}: {sorted(r.tools)}" for r in robots)
        return f"no robot carries tool {task.tool!r} (robots' tools: {sets})"
    tried = "; ".join(f"{r.name} cannot reach the {' or '.join(r.unreached(task))}"
                      for r in with_tool)
    return f"no robot with tool {task.tool!r} reaches both the part and its drop-off ({tried})"


def allocate(tasks: Sequence[Task], robots: Sequence[RobotCapability]) -> Allocation:
    """Assign every task to one robot whose tool set contains its tool (eq. 4) and that
    reaches the part and its class's drop-off centre (`RobotCapability.can_do`).

    Rule where several robots can do a task (the greedy earliest-arrival rule): every robot
    has a cursor (at first its end-effector position) and an accumulated travel L_j (at first
    0). Priority level by priority level, repeatedly take, among the level's unassigned tasks
    and the robots able to do them, the pair (task i, robot j) with the smallest
    L_j + |x_i - cursor_j|; give task i to robot j, move cursor_j to x_i and add the distance
    to L_j. Ties go to the robot with fewer tasks, then to the earlier robot in `robots`, then
    to the earlier task in priority order. Tasks only one robot can do take part too, so that
    robot's mandatory travel counts against it. With disjoint tool sets this is exactly the
    paper's partition.
    """
    cursor = [r.ee_position.copy() for r in robots]
    load = [0.0] * len(robots)

    def cost(t: Task, j: int) -> float:
        return load[j] + float(np.linalg.norm(t.position - cursor[j]))

    def commit(t: Task, j: int) -> None:
        load[j] += float(np.linalg.norm(t.position - cursor[j]))
        cursor[j] = t.position.copy()

    return assign_greedily(tasks, robots, cost, commit)


def assign_greedily(
    tasks: Sequence[Task],
    robots: Sequence[RobotCapability],
    cost: Callable[[Task, int], float],
    commit: Callable[[Task, int], None],
) -> Allocation:
    """The greedy rule both allocations share: priority level by priority level, repeatedly
    the pair (task, robot j able to do it) of least `cost(task, j)` (ties: the robot with
    fewer tasks, then the earlier robot, then the earlier task) is assigned, and
    `commit(task, j)` updates what the cost depends on. A task no robot can do is
    unassigned, with its reason."""
    check_robots(robots)
    assigned: dict[str, list[Task]] = {r.name: [] for r in robots}
    unassigned: list[Unassigned] = []
    for _, level in priority_levels(tasks):
        remaining: list[tuple[Task, list[int]]] = []
        for t in level:
            capable = [j for j, r in enumerate(robots) if r.can_do(t)]
            if capable:
                remaining.append((t, capable))
            else:
                why = unassignable_reason(t, robots)
                unassigned.append(Unassigned(t.id, t.label, t.priority, t.tool, why))
        while remaining:
            _, _, j, k = min(
                (cost(t, j), len(assigned[robots[j].name]), j, k)
                for k, (t, capable) in enumerate(remaining)
                for j in capable
            )
            t, _ = remaining.pop(k)
            commit(t, j)
            assigned[robots[j].name].append(t)
    return Allocation(
        assigned={name: tuple(ts) for name, ts in assigned.items()},
        unassigned=tuple(unassigned),
    )
