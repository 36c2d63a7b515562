"""Which tasks the object-level precedence holds back (a mixin of `DisassemblyLoop`, through
`LoopSchedule`): the table's `held_by` on what is seen, merged with the cell file's relations
by id (`tasks.cell_precedence`); tasks held behind a part never to be tried again, or behind a
part of the cell model that no scan has detected, stay out of the plan."""

from __future__ import annotations

from functools import cached_property

from takeapart.tasks.cell_precedence import (
    CellRelation,
    cell_relations,
    merge_relations,
    resolve_cell_relations,
)
from takeapart.tasks.objects import TaskState
from takeapart.tasks.precedence import held_by_relations


class LoopRelations:
    @cached_property
    def cell_relations(self) -> tuple[CellRelation, ...]:
        """The cell file's relations by id (`tasks.cell_precedence`)."""
        return cell_relations(self.cell)

    def _relations(self, objects) -> dict[str, frozenset[str]]:
        """The object-level relation on `objects`: the table's `held_by` on what is seen,
        merged with the cell's relations by id (which win where the two disagree)."""
        seen = held_by_relations(objects, self.table)
        if not self.cell_relations:
            return seen
        by_id, _ = resolve_cell_relations(self.cell_relations, self.cell_ids)
        return merge_relations(by_id, seen)

    def _held_unseen(self, out: set[str]) -> set[str]:
        """The pending tasks that a relation by id holds behind a part of the cell model that
        no scan has detected: left out of the plan (the part may still hold them) and reported
        once as a failure, which a later success clears."""
        if not self.cell_relations:
            return set()
        _, unseen = resolve_cell_relations(self.cell_relations, self.cell_ids)
        states = self.book.states()
        back: set[str] = set()
        for i, parts in unseen.items():
            if i in out or states.get(i) != TaskState.PENDING:
                continue
            back.add(i)
            failure = {"id": i, "reason": f"held by {', '.join(parts)}, which no scan has "
                       "detected"}  # fmt: skip
            if failure not in self.failed:
                self.failed.append(failure)
                self._event("", "held_back", f"{i}: {failure['reason']}")
        return back

    def _held_back(
        self,
        out: set[str],
        waiting: set[str] = frozenset(),
        held: dict[str, frozenset[str]] | None = None,
    ) -> set[str]:
        """The tasks that a task never to be tried again (`out`) still holds (`held_by`,
        transitively): left out of the plan with it, so that a module whose screw was not
        taken out is never lifted (seen on the full pack: a screw given up, then the module's
        lift met it). Class precedence (`after`) holds nothing back this way, nor does a part
        lost and searched for. Reported once as a failure, which a later success clears.
        `waiting` (within `out`) are tasks left out while they wait for a part not detected;
        `held` the object-level relation on the book (default: `_relations` of its objects)."""
        if held is None:
            held = self._relations(self.book.objects)
        states = self.book.states()
        back: set[str] = set()
        grew = True
        while grew:
            grew = False
            for i, holders in held.items():
                if i in out or i in back or states.get(i) != TaskState.PENDING:
                    continue
                why = sorted(h for h in holders & (out | back)
                             if states.get(h) != TaskState.COMPLETED)  # fmt: skip
                if not why:
                    continue
                back.add(i)
                grew = True
                gone = ("waits for a part no scan has detected" if set(why) <= waiting
                        else "the job gave up")  # fmt: skip
                failure = {"id": i, "reason": f"held by {', '.join(why)}, which {gone}"}
                if failure not in self.failed:  # asked at every choice: reported once
                    self.failed.append(failure)
                    self._event("", "held_back", f"{i}: {failure['reason']}")
        return back
