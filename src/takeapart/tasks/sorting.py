"""Stage 2: priority-based sorting, O' = pi(O) (eq. 3).

Every task carries the priority score its class has in the lookup table; sorting by it gives
the predetermined disassembly sequence (screws before the battery module, ...). Ties inside a
priority level are broken by label and id only to make the output deterministic: they carry no
meaning, because Stage 4 reorders each level by travel distance.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from takeapart.tasks.objects import Task


def _id_key(task_id: str) -> tuple[str, int, str]:
    stem, _, num = task_id.rpartition("_")
    if stem and num.isdigit():
        return (stem, int(num), "")
    return (task_id, 0, task_id)


def priority_sort(tasks: Iterable[Task]) -> tuple[Task, ...]:
    """O' = pi(O): the tasks by (priority, label, instance number)."""
    return tuple(sorted(tasks, key=lambda t: (t.priority, t.label, _id_key(t.id))))


def priority_levels(tasks: Iterable[Task]) -> tuple[tuple[int, tuple[Task, ...]], ...]:
    """The sorted tasks cut into levels of equal priority: ((priority, tasks), ...)."""
    levels: list[tuple[int, list[Task]]] = []
    for t in priority_sort(tasks):
        if levels and levels[-1][0] == t.priority:
            levels[-1][1].append(t)
        else:
            levels.append((t.priority, [t]))
    return tuple((p, tuple(ts)) for p, ts in levels)


def id_sort_key(task_id: str) -> tuple[str, int, str]:
    """Natural order of ids (`cable_2` before `cable_10`)."""
    return _id_key(task_id)


def sorted_ids(ids: Sequence[str]) -> list[str]:
    return sorted(ids, key=_id_key)
