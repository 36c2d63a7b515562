"""The task layer: the paper's Task Planner (Stages 1-4, Table I, eqs. 2-6) and its
closed-loop task-state update, independent of any simulator or motion planner.

One concern per module:

- `lookup`     the expert lookup table as validated data (YAML)
- `policy`     the release policy (sequential as in the paper, or concurrent)
- `objects`    Stage 1: detections -> instance tasks with stable ids; o_i of eq. 2
- `sorting`    Stage 2: priority sorting O' = pi(O) (eq. 3)
- `allocation` Stage 3: tool-based assignment to robots (eq. 4)
- `ordering`   Stage 4: distance-cost ordering within priority levels (eqs. 5-6)
- `state`      the closed loop: association across scans and the state machine
- `release`    which robot may start which task now
- `planner`    `plan_tasks(...) -> TaskPlan`, whose `to_dict()` is `takeapart tasks --json`
"""

from takeapart.tasks.allocation import Allocation, RobotCapability, Unassigned, allocate
from takeapart.tasks.lookup import DEFAULT_TOOLS, LookupRow, LookupTable
from takeapart.tasks.objects import (
    ComponentClass,
    SceneTasks,
    Skipped,
    Task,
    TaskState,
    build_tasks,
    group_by_class,
)
from takeapart.tasks.ordering import best_order, exact_order, heuristic_order, order_tasks
from takeapart.tasks.planner import PlannedTask, TaskPlan, plan_tasks
from takeapart.tasks.policy import Concurrency, ReleasePolicy
from takeapart.tasks.release import ReleaseDecision, release
from takeapart.tasks.sorting import priority_levels, priority_sort
from takeapart.tasks.state import ScanReport, TaskBook, TaskStateError, TrackedObject

__all__ = [
    "DEFAULT_TOOLS",
    "Allocation",
    "ComponentClass",
    "Concurrency",
    "LookupRow",
    "LookupTable",
    "PlannedTask",
    "ReleaseDecision",
    "ReleasePolicy",
    "RobotCapability",
    "ScanReport",
    "SceneTasks",
    "Skipped",
    "Task",
    "TaskBook",
    "TaskPlan",
    "TaskState",
    "TaskStateError",
    "TrackedObject",
    "Unassigned",
    "allocate",
    "best_order",
    "build_tasks",
    "exact_order",
    "group_by_class",
    "heuristic_order",
    "order_tasks",
    "plan_tasks",
    "priority_levels",
    "priority_sort",
    "release",
]
