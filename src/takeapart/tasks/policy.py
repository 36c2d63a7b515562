"""The release policy: who may start a task when several robots share one cell.

The paper runs its robots one at a time, strictly in lookup-table order: after each action
the active robot returns to its observation pose and the scene is re-scanned before the next
action is committed. With two arms that hold different tools this leaves one arm idle while
the other works. `concurrent` execution lets every robot start its next task as soon as the
tasks it depends on are completed. Both are one configuration value so a run can say which one
it used.

- `concurrency: sequential` -- at most one task in progress in the whole cell; the next one is
  the earliest released task in (priority, planned order, robot order).
- `concurrency: concurrent` -- each idle robot starts the first released task of its own list.
- `priority_gates: true` -- across robots, a class may only start when every task of a class
  with a smaller priority number is completed (strict table order). With `false` only the
  explicit `after` precedence of the table gates across robots.
- `list_order: true` -- within one robot's own list the priority order holds (a task waits
  for the list's tasks of a smaller priority number). With `false` the priorities only order
  each robot's choice among the tasks whose precedence (`after`, `held_by`) is met: "every
  robot works whenever precedence allows".

The paper's behaviour is `sequential` with `priority_gates: true` (the default).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from takeapart.errors import ConfigError


class Concurrency(StrEnum):
    SEQUENTIAL = "sequential"
    CONCURRENT = "concurrent"


@dataclass(frozen=True)
class ReleasePolicy:
    """How tasks are released to robots (see the module docstring)."""

    concurrency: Concurrency = Concurrency.SEQUENTIAL
    priority_gates: bool = True
    list_order: bool = True

    @classmethod
    def paper(cls) -> ReleasePolicy:
        """One robot at a time, strictly in table order."""
        return cls(Concurrency.SEQUENTIAL, True)

    @classmethod
    def from_mapping(
        cls, data: Any, source: str = "<release policy>", prefix: str = "release"
    ) -> ReleasePolicy:
        """Validate a mapping such as `{concurrency: concurrent, priority_gates: false}`.

        Raises `ConfigError` naming `source`, the field (`prefix.concurrency`, ...) and what was
        expected.
        """
        if data is None:
            return cls()
        if not isinstance(data, Mapping):
            raise ConfigError(source, prefix, f"expected a mapping, got {type(data).__name__}")
        allowed = {"concurrency", "priority_gates", "list_order"}
        for key in data:
            if key not in allowed:
                raise ConfigError(
                    source, f"{prefix}.{key}", f"unknown key; expected one of {sorted(allowed)}"
                )
        concurrency = cls.concurrency
        if "concurrency" in data:
            value = data["concurrency"]
            choices = [c.value for c in Concurrency]
            if not isinstance(value, str) or value not in choices:
                raise ConfigError(
                    source, f"{prefix}.concurrency", f"expected one of {choices}, got {value!r}"
                )
            concurrency = Concurrency(value)
        flags = {}
        for key in ("priority_gates", "list_order"):
            value = data.get(key, getattr(cls, key))
            if not isinstance(value, bool):
                raise ConfigError(
                    source, f"{prefix}.{key}", f"expected true or false, got {value!r}"
                )
            flags[key] = value
        return cls(concurrency, **flags)

    def to_dict(self) -> dict[str, Any]:
        return {
            "concurrency": self.concurrency.value,
            "priority_gates": self.priority_gates,
            "list_order": self.list_order,
        }
