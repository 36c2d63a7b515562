"""The expert lookup table (paper, Stage 2 and Table I) as data.

The paper encodes the disassembly procedure as hard expert rules rather than soft costs: each
component class has a priority score pi, a required tool and, implicitly, the classes that must
be gone first ("screws before the battery module"). Here the table is a YAML file, so a new
class is a new row and a wrong row stops the run with an error that names the file, the row
and what was expected.

Semantics:

- `priority`: an integer, smaller = earlier (Table I: screws 1 before the battery module 2).
  Classes with equal priority form one priority level: nothing orders them except an explicit
  `after`; the distance ordering of Stage 4 mixes them freely.
- `after`: classes whose every instance must be completed before this class may start
  (precedence). It must name classes of equal or smaller priority number, so precedence never
  contradicts the priority order, and it must not form a cycle.
- Within one robot's list the priority order always implies precedence. Whether it also gates
  release across robots is the release policy's `priority_gates` (see `policy.py`).
- `held_by`: object-level precedence, as a disassembly expert states it ("the screws of module
  k before module k", "the busbar joining modules 1 and 2 before either"): a list of
  `{class: C, within_m: d}`. An instance of this class waits only for the instances of C whose
  footprint in plan view (their detected pose and extent) lies within d metres of its own
  footprint. For a class named in both `after` and `held_by`, `held_by` refines `after`: only the
  holding instances gate, not the whole class (unless the release policy's `priority_gates`
  gates the whole priority level anyway, as the paper's sequential schedule does). It follows
  the same rules as `after` (known classes, equal or smaller priority number, no cycle).
  Resolution on instances: `takeapart.tasks.precedence`.

File layout (`src/takeapart/config/lookup_table.yaml`)::

    classes:
      - {class: screw, priority: 1, tool: three_finger_gripper, safety: "..."}
      - {class: leaf_cell, priority: 2, tool: vacuum_gripper, after: [screw]}
        held_by: [{class: screw, within_m: 0.0}]          # optional, object level
    release: {concurrency: sequential, priority_gates: true}   # optional
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Collection, Iterable, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from takeapart.errors import ConfigError
from takeapart.tasks.policy import ReleasePolicy

#: The tools known to the project (the UR10e cell's end effectors).
DEFAULT_TOOLS: frozenset[str] = frozenset({"three_finger_gripper", "vacuum_gripper"})

#: The class labels used across the project (perception's classes).
PROJECT_CLASSES: tuple[str, ...] = ("screw", "leaf_cell", "service_plug", "busbar", "cable")

_LABEL_RE = re.compile(r"^[a-z][a-z0-9_]*$")
_ROW_KEYS = ("class", "priority", "tool", "after", "held_by", "safety")
_HELD_BY_KEYS = ("class", "within_m")
_TOP_KEYS = ("classes", "release")


@dataclass(frozen=True)
class HeldBy:
    """Object-level precedence of one row: the instances of `label` within `within_m` (plan
    view, footprint to footprint) of an instance of the row's class are completed first."""

    label: str
    within_m: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"class": self.label, "within_m": self.within_m}


@dataclass(frozen=True)
class LookupRow:
    """One row of the table: a component class, its priority, tool, precedence, safety note."""

    label: str
    priority: int
    tool: str
    after: tuple[str, ...] = ()
    safety: str | None = None
    held_by: tuple[HeldBy, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.after, str | tuple):
            object.__setattr__(self, "after", tuple(self.after))
        if not isinstance(self.held_by, tuple):
            object.__setattr__(self, "held_by", tuple(self.held_by))

    @property
    def held_by_labels(self) -> frozenset[str]:
        return frozenset(h.label for h in self.held_by)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"class": self.label, "priority": self.priority, "tool": self.tool}
        if self.after:
            out["after"] = list(self.after)
        if self.held_by:
            out["held_by"] = [h.to_dict() for h in self.held_by]
        if self.safety is not None:
            out["safety"] = self.safety
        return out


@dataclass(frozen=True)
class LookupTable:
    """A validated lookup table. Construct with `load`, `default`, `from_mapping` or directly
    from rows; every path runs the same checks and raises `ConfigError` naming `source`."""

    rows: tuple[LookupRow, ...]
    known_tools: frozenset[str] = DEFAULT_TOOLS
    release: ReleasePolicy = field(default_factory=ReleasePolicy)
    source: str = "<lookup table>"

    def __post_init__(self) -> None:
        object.__setattr__(self, "rows", tuple(self.rows))
        object.__setattr__(self, "known_tools", frozenset(self.known_tools))
        self._validate()

    # ----------------------------------------------------------------- construction
    @classmethod
    def default(cls, known_tools: Collection[str] = DEFAULT_TOOLS) -> LookupTable:
        """The project's default table (the paper's Table I)."""
        ref = resources.files("takeapart.config").joinpath("lookup_table.yaml")
        text = ref.read_text(encoding="utf-8")
        return cls.from_yaml(text, source=str(ref), known_tools=known_tools)

    @classmethod
    def load(cls, path: str | Path, known_tools: Collection[str] = DEFAULT_TOOLS) -> LookupTable:
        """Read and validate a lookup-table YAML file."""
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(str(path), "<file>", f"cannot read the file: {exc}") from exc
        return cls.from_yaml(text, source=str(path), known_tools=known_tools)

    @classmethod
    def from_yaml(
        cls, text: str, source: str = "<lookup table>", known_tools: Collection[str] = DEFAULT_TOOLS
    ) -> LookupTable:
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ConfigError(source, "<file>", f"not valid YAML: {exc}") from exc
        return cls.from_mapping(data, source=source, known_tools=known_tools)

    @classmethod
    def from_mapping(
        cls, data: Any, source: str = "<lookup table>", known_tools: Collection[str] = DEFAULT_TOOLS
    ) -> LookupTable:
        """Validate the parsed YAML document (a mapping with `classes` and optional
        `release`)."""
        if not isinstance(data, Mapping):
            raise ConfigError(
                source,
                "<top level>",
                f"expected a mapping with key 'classes', got {type(data).__name__}",
            )
        for key in data:
            if key not in _TOP_KEYS:
                raise ConfigError(
                    source, str(key), f"unknown key; expected one of {list(_TOP_KEYS)}"
                )
        if "classes" not in data:
            raise ConfigError(source, "classes", "missing; expected a list of rows")
        raw_rows = data["classes"]
        if not isinstance(raw_rows, list):
            raise ConfigError(
                source, "classes", f"expected a list of rows, got {type(raw_rows).__name__}"
            )
        rows = tuple(_parse_row(raw, i, source) for i, raw in enumerate(raw_rows))
        release = ReleasePolicy.from_mapping(data.get("release"), source=source)
        return cls(rows=rows, known_tools=frozenset(known_tools), release=release, source=source)

    # ------------------------------------------------------------------- validation
    def _validate(self) -> None:
        src = self.source
        if not self.rows:
            raise ConfigError(src, "classes", "expected at least one row")
        seen: dict[str, int] = {}
        for i, row in enumerate(self.rows):
            where = f"classes[{i}]"
            if not isinstance(row, LookupRow):
                raise ConfigError(src, where, f"expected a LookupRow, got {type(row).__name__}")
            if not isinstance(row.label, str) or not _LABEL_RE.match(row.label):
                raise ConfigError(
                    src,
                    f"{where}.class",
                    f"expected a lower-case identifier such as 'leaf_cell', got {row.label!r}",
                )
            if row.label in seen:
                raise ConfigError(
                    src,
                    f"{where}.class",
                    f"duplicate class {row.label!r} (already in classes[{seen[row.label]}]); "
                    "expected each class once",
                )
            seen[row.label] = i
            if isinstance(row.priority, bool) or not isinstance(row.priority, int):
                raise ConfigError(
                    src, f"{where}.priority", f"expected an integer, got {row.priority!r}"
                )
            if row.tool not in self.known_tools:
                raise ConfigError(
                    src,
                    f"{where}.tool",
                    f"unknown tool {row.tool!r}; expected one of {sorted(self.known_tools)}",
                )
            if row.safety is not None and not isinstance(row.safety, str):
                raise ConfigError(src, f"{where}.safety", f"expected text, got {row.safety!r}")
            if not isinstance(row.after, tuple):
                raise ConfigError(
                    src, f"{where}.after", f"expected a list of class names, got {row.after!r}"
                )
            for a in row.after:
                if not isinstance(a, str):
                    raise ConfigError(src, f"{where}.after", f"expected class names, got {a!r}")
            if len(set(row.after)) != len(row.after):
                raise ConfigError(src, f"{where}.after", f"lists a class twice: {list(row.after)}")
        for i, row in enumerate(self.rows):
            for a in row.after:
                if a == row.label:
                    raise ConfigError(
                        src,
                        f"classes[{i}].after",
                        f"class {row.label!r} cannot come after itself",
                    )
                if a not in seen:
                    raise ConfigError(
                        src,
                        f"classes[{i}].after",
                        f"unknown class {a!r}; expected one of the table's classes {sorted(seen)}",
                    )
        for i, row in enumerate(self.rows):
            _check_held_by(row, i, seen, src)
        cycle = _find_cycle({r.label: (*r.after, *r.held_by_labels) for r in self.rows})
        if cycle is not None:
            first = seen[cycle[0]]
            raise ConfigError(
                src,
                f"classes[{first}].after",
                "precedence cycle "
                + " -> ".join(cycle)
                + " (a -> b: a comes after b); expected an acyclic 'after'/'held_by' order",
            )
        by_label = {r.label: r for r in self.rows}
        for i, row in enumerate(self.rows):
            for key, names in (("after", row.after), ("held_by", row.held_by_labels)):
                for a in sorted(names):
                    if by_label[a].priority > row.priority:
                        raise ConfigError(
                            src,
                            f"classes[{i}].{key}",
                            f"{row.label!r} (priority {row.priority}) cannot come after {a!r} "
                            f"(priority {by_label[a].priority}); expected '{key}' to name "
                            "classes with an equal or smaller priority number",
                        )

    # -------------------------------------------------------------------- queries
    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(r.label for r in self.rows)

    def __contains__(self, label: object) -> bool:
        return any(r.label == label for r in self.rows)

    def row(self, label: str) -> LookupRow:
        for r in self.rows:
            if r.label == label:
                return r
        raise KeyError(f"class {label!r} is not in the lookup table {self.source}")

    def priority(self, label: str) -> int:
        return self.row(label).priority

    def tool(self, label: str) -> str:
        return self.row(label).tool

    def sorted_rows(self) -> tuple[LookupRow, ...]:
        """Rows in table order: by priority, then in file order."""
        return tuple(sorted(self.rows, key=lambda r: r.priority))

    def after_closure(self, label: str) -> frozenset[str]:
        """Every class that must be completed before `label` by explicit precedence
        (transitive)."""
        by_label = {r.label: r for r in self.rows}
        return _closure(label, lambda c: by_label[c].after)

    def class_level_closure(self, label: str) -> frozenset[str]:
        """Every class whose every instance must be completed before `label` when the
        object-level `held_by` rules are applied to the instances: the `after` closure in
        which each row's own `held_by` classes are left out (they gate instance by instance,
        `takeapart.tasks.precedence`), followed transitively through the other rows."""
        by_label = {r.label: r for r in self.rows}

        def direct(c: str) -> tuple[str, ...]:
            row = by_label[c]
            return tuple(a for a in row.after if a not in row.held_by_labels)

        return _closure(label, direct)

    def predecessors(
        self, label: str, *, priority_gates: bool, object_level: bool = False
    ) -> frozenset[str]:
        """Classes whose tasks must all be completed before a task of `label` may start:
        the explicit `after` closure (with `object_level`, the closure that leaves the
        `held_by` classes to the instance-level rule), plus, when `priority_gates`, every
        class with a smaller priority number."""
        pred = set(self.class_level_closure(label) if object_level else self.after_closure(label))
        if priority_gates:
            p = self.priority(label)
            pred.update(r.label for r in self.rows if r.priority < p)
        return frozenset(pred)

    def with_release(self, release: ReleasePolicy) -> LookupTable:
        return LookupTable(self.rows, self.known_tools, release, self.source)

    def to_dict(self) -> dict[str, Any]:
        return {
            "classes": [r.to_dict() for r in self.rows],
            "release": self.release.to_dict(),
        }


def _closure(label: str, direct: Callable[[str], Iterable[str]]) -> frozenset[str]:
    """Every class reachable from `label` through `direct` (not `label` itself, unless a
    cycle leads back to it; the table's validation rules cycles out)."""
    out: set[str] = set()
    stack = list(direct(label))
    while stack:
        c = stack.pop()
        if c not in out:
            out.add(c)
            stack.extend(direct(c))
    return frozenset(out)


def _parse_row(raw: Any, i: int, source: str) -> LookupRow:
    where = f"classes[{i}]"
    if not isinstance(raw, Mapping):
        raise ConfigError(
            source, where, f"expected a mapping with keys {list(_ROW_KEYS[:3])}, got {raw!r}"
        )
    for key in raw:
        if key not in _ROW_KEYS:
            raise ConfigError(
                source, f"{where}.{key}", f"unknown key; expected one of {list(_ROW_KEYS)}"
            )
    for key in ("class", "priority", "tool"):
        if key not in raw:
            raise ConfigError(source, f"{where}.{key}", "missing; this key is required")
    label = raw["class"]
    if not isinstance(label, str):
        raise ConfigError(source, f"{where}.class", f"expected a class name, got {label!r}")
    priority = raw["priority"]
    if isinstance(priority, bool) or not isinstance(priority, int):
        raise ConfigError(source, f"{where}.priority", f"expected an integer, got {priority!r}")
    tool = raw["tool"]
    if not isinstance(tool, str):
        raise ConfigError(source, f"{where}.tool", f"expected a tool name, got {tool!r}")
    after_raw = raw.get("after", [])
    if after_raw is None:
        after_raw = []
    if isinstance(after_raw, str) or not isinstance(after_raw, list):
        raise ConfigError(
            source, f"{where}.after", f"expected a list of class names, got {after_raw!r}"
        )
    for a in after_raw:
        if not isinstance(a, str):
            raise ConfigError(
                source, f"{where}.after", f"expected a list of class names, got {a!r} in it"
            )
    safety = raw.get("safety")
    if safety is not None and not isinstance(safety, str):
        raise ConfigError(source, f"{where}.safety", f"expected text, got {safety!r}")
    held_by = _parse_held_by(raw.get("held_by"), f"{where}.held_by", source)
    return LookupRow(
        label=label,
        priority=priority,
        tool=tool,
        after=tuple(after_raw),
        safety=safety,
        held_by=held_by,
    )


def _parse_held_by(raw: Any, where: str, source: str) -> tuple[HeldBy, ...]:
    if raw is None:
        return ()
    if not isinstance(raw, list):
        raise ConfigError(
            source, where, f"expected a list of {{class: NAME, within_m: METRES}}, got {raw!r}"
        )
    out = []
    for j, item in enumerate(raw):
        at = f"{where}[{j}]"
        if not isinstance(item, Mapping):
            raise ConfigError(
                source, at, f"expected a mapping {{class: NAME, within_m: METRES}}, got {item!r}"
            )
        for key in item:
            if key not in _HELD_BY_KEYS:
                raise ConfigError(
                    source, f"{at}.{key}", f"unknown key; expected one of {list(_HELD_BY_KEYS)}"
                )
        if "class" not in item:
            raise ConfigError(source, f"{at}.class", "missing; this key is required")
        label = item["class"]
        if not isinstance(label, str):
            raise ConfigError(source, f"{at}.class", f"expected a class name, got {label!r}")
        within = item.get("within_m", 0.0)
        if isinstance(within, bool) or not isinstance(within, int | float):
            raise ConfigError(source, f"{at}.within_m", f"expected metres, got {within!r}")
        out.append(HeldBy(label, float(within)))
    return tuple(out)


def _check_held_by(row: LookupRow, i: int, seen: Mapping[str, int], src: str) -> None:
    where = f"classes[{i}].held_by"
    names: set[str] = set()
    for j, h in enumerate(row.held_by):
        if not isinstance(h, HeldBy):
            raise ConfigError(src, f"{where}[{j}]", f"expected a HeldBy, got {h!r}")
        if h.label == row.label:
            raise ConfigError(
                src, f"{where}[{j}].class", f"class {row.label!r} cannot be held by itself"
            )
        if h.label not in seen:
            raise ConfigError(
                src,
                f"{where}[{j}].class",
                f"unknown class {h.label!r}; expected one of the table's classes {sorted(seen)}",
            )
        if h.label in names:
            raise ConfigError(src, f"{where}[{j}].class", f"lists class {h.label!r} twice")
        names.add(h.label)
        if not math.isfinite(h.within_m) or h.within_m < 0.0:
            raise ConfigError(
                src,
                f"{where}[{j}].within_m",
                f"expected a finite distance >= 0 m, got {h.within_m!r}",
            )


def _find_cycle(graph: Mapping[str, Iterable[str]]) -> list[str] | None:
    """A cycle in the `after` graph as [a, b, ..., a], or None. Deterministic (row order)."""
    white, grey, black = 0, 1, 2
    colour = dict.fromkeys(graph, white)
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        colour[node] = grey
        path.append(node)
        for nxt in graph.get(node, ()):
            if nxt not in colour:
                continue
            if colour[nxt] == grey:
                return path[path.index(nxt) :] + [nxt]
            if colour[nxt] == white:
                found = visit(nxt)
                if found is not None:
                    return found
        path.pop()
        colour[node] = black
        return None

    for node in graph:
        if colour[node] == white:
            found = visit(node)
            if found is not None:
                return found
    return None
