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

The package's names are loaded lazily (PEP 562 `__getattr__`): `from takeapart.tasks import X`
imports only the module that defines X, so a command that needs the lookup table does not pay
for `state` (which imports scipy.optimize: about 1.2 s of `takeapart cell`).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

# `release` is also the name of a submodule: once `takeapart.tasks.release` is imported the
# package's attribute would be that module, shadowing the function, so this one name is bound
# eagerly (as before; its module needs no scipy)
from takeapart.tasks.release import release

_SUBMODULES = frozenset(
    {"allocation", "lookup", "objects", "ordering", "placement", "planner", "policy"}
    | {"precedence", "sorting", "state"}
)
_EXPORTS = {
    "Allocation": "allocation",
    "RobotCapability": "allocation",
    "Unassigned": "allocation",
    "allocate": "allocation",
    "DEFAULT_TOOLS": "lookup",
    "LookupRow": "lookup",
    "LookupTable": "lookup",
    "ComponentClass": "objects",
    "SceneTasks": "objects",
    "Skipped": "objects",
    "Task": "objects",
    "TaskState": "objects",
    "build_tasks": "objects",
    "group_by_class": "objects",
    "best_order": "ordering",
    "exact_order": "ordering",
    "heuristic_order": "ordering",
    "order_tasks": "ordering",
    "PlannedTask": "planner",
    "TaskPlan": "planner",
    "plan_tasks": "planner",
    "Concurrency": "policy",
    "ReleasePolicy": "policy",
    "ReleaseDecision": "release",
    "priority_levels": "sorting",
    "priority_sort": "sorting",
    "ScanReport": "state",
    "TaskBook": "state",
    "TaskStateError": "state",
    "TrackedObject": "state",
}


def __getattr__(name: str) -> Any:
    if name in _SUBMODULES:  # `takeapart.tasks.state` after a bare `import takeapart.tasks`
        return importlib.import_module(f"{__name__}.{name}")
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS, *_SUBMODULES})


if TYPE_CHECKING:  # for type checkers and editors: the names, imported eagerly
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
