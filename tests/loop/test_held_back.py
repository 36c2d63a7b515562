"""A task the loop gives up still holds what it holds (`LoopSchedule._held_back`): a module
whose screw was not taken out is never lifted, and what the module holds in turn (the busbar
beside it, by the default table's `held_by`) waits with it. Worked by hand on the default
pack's layout: two screws over each module, the busbar between modules 1 and 2."""

from __future__ import annotations

from takeapart.loop_schedule import LoopSchedule
from takeapart.perception.detection import Detection
from takeapart.tasks.lookup import LookupTable
from takeapart.tasks.objects import TaskState
from takeapart.tasks.state import TaskBook
from takeapart.world.transforms import pose


class _Schedule(LoopSchedule):
    """The schedule's bookkeeping alone: a task book, the table, the failures and events."""

    def __init__(self, book: TaskBook, table: LookupTable, relations=(), cell_ids=None):
        self.book, self.table, self.failed, self.events = book, table, [], []
        self.cell_relations, self.cell_ids = tuple(relations), dict(cell_ids or {})

    def _event(self, robot: str, kind: str, detail: str) -> None:
        self.events.append((kind, detail))


def _pack_book() -> tuple[TaskBook, dict[str, str]]:
    """The book after a scan of the pack, and each screw's module (by position, not id)."""
    table = LookupTable.default()
    dets = [Detection("leaf_cell", pose((x, 0.12, 0.0275)), extent=(0.22, 0.30, 0.035))
            for x in (-0.26, 0.0, 0.26)]  # fmt: skip
    dets += [Detection("screw", pose((x, 0.0, 0.049)), extent=(0.012, 0.012, 0.008))
             for x in (-0.34, -0.18, -0.08, 0.08, 0.18, 0.34)]  # fmt: skip
    dets.append(Detection("busbar", pose((-0.13, -0.085, 0.014)), extent=(0.14, 0.03, 0.008)))
    book = TaskBook.from_detections(dets, table)
    modules = {o.id: o.position for o in book.objects if o.label == "leaf_cell"}
    owner = {}
    for o in book.objects:
        if o.label == "screw":
            owner[o.id] = min(modules, key=lambda m: abs(modules[m][0] - o.position[0]))
    return book, owner


def _by_x(book: TaskBook, label: str) -> list[str]:
    return [o.id for o in sorted((o for o in book.objects if o.label == label),
                                 key=lambda o: o.position[0])]  # fmt: skip


def test_a_screw_given_up_holds_its_module_and_what_the_module_holds():
    book, owner = _pack_book()
    loop = _Schedule(book, LookupTable.default())
    first_screw = _by_x(book, "screw")[0]  # over the first module
    m1, m2, m3 = _by_x(book, "leaf_cell")
    busbar = _by_x(book, "busbar")[0]
    assert owner[first_screw] == m1
    assert loop._held_back({first_screw}) == {m1, busbar}
    assert [f["id"] for f in loop.failed] == [m1, busbar]
    assert first_screw in loop.failed[0]["reason"] and m1 in loop.failed[1]["reason"]
    loop._held_back({first_screw})  # asked again: nothing reported twice
    assert len(loop.failed) == 2 and [k for k, _ in loop.events] == ["held_back"] * 2
    # the third module's screw: the third module alone (the busbar is clear of it)
    assert loop._held_back({_by_x(book, "screw")[-1]}) == {m3}
    assert m2 not in loop._held_back({first_screw, _by_x(book, "screw")[-1]})


def test_nothing_is_held_back_by_a_task_done_or_by_class_precedence_alone():
    book, _ = _pack_book()
    screws = _by_x(book, "screw")
    done = book.start(screws[0], "r1").finish(screws[0])
    obj = done.get(screws[0])
    done = done._replace_obj(obj._to(TaskState.COMPLETED, done.scan, "confirmed"))
    assert _Schedule(done, LookupTable.default())._held_back({screws[0]}) == set()
    # the third module given up holds nothing (the busbar is held by the first two alone)
    loop = _Schedule(book, LookupTable.default())
    assert loop._held_back({_by_x(book, "leaf_cell")[2]}) == set() and loop.failed == []
    # nor does a class's precedence (`after`): a screw given up holds no cable or plug back
    assert loop._held_back({screws[0]}) <= {o.id for o in book.objects
                                             if o.label in ("leaf_cell", "busbar")}


def test_a_part_of_the_cell_model_not_detected_holds_what_the_cell_file_puts_after_it():
    """The cell's relation by id `screw_9 before the first module`, with screw_9 in the model
    but not in the book: the module waits (left out, reported), and the busbar that the module
    holds by the table's rule waits with it; once the screw is matched, it is a task that holds
    the module like any other."""
    from takeapart.tasks.cell_precedence import CellRelation

    book, _ = _pack_book()
    m1, m2, m3 = _by_x(book, "leaf_cell")
    busbar = _by_x(book, "busbar")[0]
    cell_ids = {m1: "leaf_cell_1", m2: "leaf_cell_2", m3: "leaf_cell_3", busbar: "busbar_1"}
    rel = [CellRelation(0, "screw_9", "leaf_cell_1")]
    loop = _Schedule(book, LookupTable.default(), rel, cell_ids)
    unseen = loop._held_unseen(set())
    assert unseen == {m1}
    assert loop.failed == [{"id": m1, "reason": "held by screw_9, which no scan has detected"}]
    assert loop._held_back(unseen, unseen) == {busbar}
    assert loop.failed[1] == {"id": busbar, "reason": f"held by {m1}, which waits for a part no "
                              "scan has detected"}  # fmt: skip
    loop._held_unseen(set())
    assert len(loop.failed) == 2  # reported once
    # the screw seen (matched to a task of the book: here the one over the third module):
    # nothing is held unseen, and the relation holds the first module behind that task, the
    # table's rule the third
    screw = _by_x(book, "screw")[-1]
    seen = _Schedule(book, LookupTable.default(), rel, cell_ids | {screw: "screw_9"})
    assert seen._held_unseen(set()) == set()
    assert screw in seen._relations(book.objects)[m1]
    assert seen._held_back({screw}) == {m1, m3, busbar}
