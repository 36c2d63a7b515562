"""Object-level precedence written by the cell's component ids (issue 16).

The lookup table states object-level precedence as a rule per class (`held_by`, resolved on
what is seen: `precedence.py`). A disassembly expert also writes it against the product
itself, by part, and the cell file takes that as its `precedence` section:

    precedence:
      - {first: [screw_1, screw_2], then: leaf_cell_1}     # the screws of module 1
      - {first: busbar_1, then: [leaf_cell_1, leaf_cell_2]} # the busbar joining them
      - {first: service_plug_1,                             # the interlock before anything
         then: [busbar_1, cable_1, leaf_cell_1, leaf_cell_2, leaf_cell_3]}  # conductive

Every part in `first` is taken out before any part in `then` starts. How it is read:

- **Ids are the cell's.** The loop's tasks carry perception's ids; the cell model's match
  (`loop_model.match_components`: each task's first-seen position against the components'
  positions, one to one per class) says which component each task stands for. A relation
  naming a disabled component binds nothing: there is nothing to take out.
- **A part not seen yet still holds.** A `then` whose `first` no scan has detected is left
  out of the plan (the user says the part is there: a module is never lifted while a screw
  that the cameras missed may still hold it), together with what it holds in turn, and
  reported as held; the loop's re-scans for parts of the model not seen look for it, and a
  later success clears the report (`resolve_cell_relations`, `LoopSchedule._next_task`).
- **Relations only add.** Before the run, the relations by id are checked against
  everything else that orders the parts (`check_cell_precedence`): the table's class-level
  `after` (the classes it leaves to `held_by` aside), its `held_by` resolved on the cell
  model's own poses and sizes, and, where the schedule releases by priority (the paper's) or
  a robot's list goes by priority, the priorities. A relation that closes a cycle with them
  could never be released, so the run refuses the cell: a `ConfigError` naming the relation
  and the cycle, as for a first part of a class the table does not take or whose tool no
  robot carries. (The issue's "busbar before either module" contradicts Table I, where the
  busbar comes after the modules; it needs a table that says so too.)
- **What is seen cannot make a deadlock.** At run time the relations by id are hard and the
  table's `held_by` on what perception reports is soft: its edges join only where they close
  no cycle (`merge_relations`), so geometry seen other than the model's never holds two
  tasks behind each other.

Written here because no library holds this model; the graph search is a plain DFS.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import SimpleNamespace

from takeapart.errors import ConfigError
from takeapart.tasks.lookup import LookupTable
from takeapart.tasks.policy import ReleasePolicy
from takeapart.tasks.precedence import held_by_relations

__all__ = [
    "CellRelation",
    "cell_relations",
    "check_cell_precedence",
    "merge_relations",
    "resolve_cell_relations",
]


@dataclass(frozen=True)
class CellRelation:
    """`first` (a component id) is taken out before `then`; `index` is the relation's place
    in the cell file's `precedence` list."""

    index: int
    first: str
    then: str

    @property
    def field(self) -> str:
        return f"precedence[{self.index}]"


def cell_relations(cell) -> tuple[CellRelation, ...]:
    """The cell file's relations as pairs of enabled components, in file order."""
    enabled = {c.id for c in cell.components}
    return tuple(
        CellRelation(i, f, t)
        for i, rel in enumerate(cell.spec.precedence)
        for f in rel.first
        for t in rel.then
        if f in enabled and t in enabled
    )


def check_cell_precedence(cell, table: LookupTable, policy: ReleasePolicy) -> None:
    """Refuse a cell whose relations by id can never all be released under `table` and
    `policy` (module docstring): a first part of a class the table does not take, or whose
    tool no robot carries, or a cycle through the hard edges. Raises `ConfigError` naming the
    cell file and the relation; returns None when every wait can end."""
    rels = cell_relations(cell)
    if not rels:
        return
    label = {c.id: c.label for c in cell.components}
    tools = sorted({r.tool.name for r in cell.robots})
    for r in rels:
        lf = label[r.first]
        if lf not in table:
            raise ConfigError(cell.source, r.field, f"{r.first} is of class {lf!r}, which the "
                              "lookup table does not list: the job never takes it out, so "
                              f"{r.then} would wait for ever")  # fmt: skip
        if table.tool(lf) not in tools:
            raise ConfigError(cell.source, r.field, f"{r.then} waits for {r.first}, whose class "
                              f"{lf!r} needs the tool {table.tool(lf)!r} that no robot carries "
                              f"(robots' tools: {', '.join(tools)})")  # fmt: skip
    edges = _hard_edges(cell, table, policy, rels)
    for r in rels:
        path = _path(edges, r.then, r.first)
        if path is None:
            continue
        steps = [f"{a} before {b} ({edges[a][b]})" for a, b in zip(path, path[1:], strict=False)]
        raise ConfigError(
            cell.source, r.field,
            f"{r.first} before {r.then} can never be released: {'; '.join(steps)}. Drop the "
            "relation, or change the lookup table's order"
            + (" (or use --schedule concurrent, which does not release by priority)"
               if "by priority" in " ".join(steps) else ""),
        )  # fmt: skip


def _hard_edges(cell, table: LookupTable, policy: ReleasePolicy,
                rels: Iterable[CellRelation]) -> dict[str, dict[str, str]]:  # fmt: skip
    """a -> {b: why a comes before b} over the enabled components: the relations by id,
    the table's class-level order, its `held_by` on the cell model's poses and sizes and,
    under the policy's priority gates or per-list order, the priorities."""
    comps = [c for c in cell.components if c.label in table]
    edges: dict[str, dict[str, str]] = {c.id: {} for c in cell.components}
    for c in comps:
        pred = table.class_level_closure(c.label)
        for p in comps:
            if p.id == c.id:
                continue
            lp, lc = table.priority(p.label), table.priority(c.label)
            if p.label in pred:
                edges[p.id].setdefault(c.id, f"the table: {c.label} after {p.label}")
            elif policy.priority_gates and lp < lc:
                edges[p.id].setdefault(c.id, f"the schedule releases by priority: "
                                       f"{p.label} {lp}, {c.label} {lc}")  # fmt: skip
            elif policy.list_order and lp < lc and table.tool(p.label) == table.tool(c.label):
                edges[p.id].setdefault(c.id, f"one robot's list goes by priority: "
                                       f"{p.label} {lp}, {c.label} {lc}")  # fmt: skip
    model = [SimpleNamespace(id=c.id, label=c.label, T_world_obj=c.T_world_part, extent=c.size)
             for c in comps]  # fmt: skip
    for o, holders in held_by_relations(model, table).items():
        for h in sorted(holders):
            edges[h].setdefault(o, f"the table's held_by, on the cell model: {h} holds {o}")
    for r in rels:
        edges[r.first].setdefault(r.then, r.field)
    return edges


def _path(edges: Mapping[str, Mapping[str, object]], src: str, dst: str) -> list[str] | None:
    """A path src -> ... -> dst along `edges` (a DFS, neighbours in sorted order), or None."""
    parent: dict[str, str | None] = {src: None}
    stack = [src]
    while stack:
        a = stack.pop()
        if a == dst:
            out = [a]
            while parent[out[-1]] is not None:
                out.append(parent[out[-1]])  # type: ignore[arg-type]
            return out[::-1]
        for b in sorted(edges.get(a, {}), reverse=True):
            if b not in parent:
                parent[b] = a
                stack.append(b)
    return None


def resolve_cell_relations(
    rels: Sequence[CellRelation], cell_ids: Mapping[str, str]
) -> tuple[dict[str, frozenset[str]], dict[str, tuple[str, ...]]]:
    """The relations by id on the loop's tasks: (task id -> ids of the tasks that hold it,
    task id -> the component ids that hold it and that no task stands for yet). `cell_ids`
    is the cell model's match (task id -> component id)."""
    tasks_of: dict[str, list[str]] = {}
    for task, comp in sorted(cell_ids.items()):
        tasks_of.setdefault(comp, []).append(task)
    held: dict[str, set[str]] = {}
    unseen: dict[str, set[str]] = {}
    for r in rels:
        for t in tasks_of.get(r.then, ()):
            firsts = tasks_of.get(r.first)
            if firsts:
                held.setdefault(t, set()).update(firsts)
            else:
                unseen.setdefault(t, set()).add(r.first)
    return (
        {k: frozenset(v) for k, v in sorted(held.items())},
        {k: tuple(sorted(v)) for k, v in sorted(unseen.items())},
    )


def merge_relations(
    hard: Mapping[str, frozenset[str]], soft: Mapping[str, frozenset[str]]
) -> dict[str, frozenset[str]]:
    """id -> holders: every hard edge, then each soft edge (in sorted order) that closes no
    cycle with those already in (module docstring). `hard` must itself be acyclic."""
    before: dict[str, set[str]] = {}  # holder -> the ids it holds
    out: dict[str, set[str]] = {}
    for i, hs in hard.items():
        for h in hs:
            before.setdefault(h, set()).add(i)
            out.setdefault(i, set()).add(h)
    for i in sorted(soft):
        out.setdefault(i, set())
        for h in sorted(soft[i]):
            if h in out[i]:
                continue
            if _path(before, i, h) is not None:  # i already comes before h: keep the hard order
                continue
            before.setdefault(h, set()).add(i)
            out[i].add(h)
    return {k: frozenset(v) for k, v in out.items()}
