"""The full pack (`config/full_pack.yaml`, issue 16): the built-in cell with its six module
screws switched on. The screws are found by the screw pass (the cell's `perception`), and the
lookup table's `held_by` holds every module behind the two screws on it. Checked against the
cell file itself: which screw stands on which module is read from the configured centres."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from takeapart.config.schema import DEFAULT_CELL
from takeapart.perception.service import DetectionService
from takeapart.tasks.lookup import LookupTable
from takeapart.tasks.precedence import held_by_relations
from takeapart.world.cell import Cell

from .cells import run_sealed

FULL_PACK = DEFAULT_CELL.with_name("full_pack.yaml")


def _screws_on_modules(cell: Cell) -> dict[str, set[str]]:
    """Module id -> the ids of the screws whose centre lies over its plan-view footprint."""
    out: dict[str, set[str]] = {}
    for m in (c for c in cell.components if c.label == "leaf_cell"):
        local = [np.linalg.inv(m.T_world_part) @ np.array([*s.T_world_part[:3, 3], 1.0])
                 for s in cell.components if s.label == "screw"]  # fmt: skip
        ids = [s.id for s in cell.components if s.label == "screw"]
        out[m.id] = {i for i, p in zip(ids, local, strict=True)
                     if np.all(np.abs(p[:2]) <= 0.5 * m.size[:2])}  # fmt: skip
    return out


def test_the_full_pack_holds_every_module_behind_its_own_two_screws():
    cell = Cell.load(FULL_PACK)
    assert cell.spec.perception.screw_pass and not Cell.load().spec.perception.screw_pass
    assert len([c for c in cell.components if c.label == "screw"]) == 6
    on = _screws_on_modules(cell)
    assert all(len(s) == 2 for s in on.values()) and len(set().union(*on.values())) == 6
    # as a perception that saw every part where the cell has it would hand them to the table
    seen = [SimpleNamespace(id=c.id, label=c.label, T_world_obj=c.T_world_part, extent=c.size)
            for c in cell.components]  # fmt: skip
    held = held_by_relations(seen, LookupTable.default())
    assert {m: set(held[m]) for m in on} == on


def test_the_cell_switches_the_screw_pass_on_in_the_loops_service():
    assert DetectionService.for_sensor(None, screw_pass=True).screw_pass is not None
    assert DetectionService.for_sensor(None).screw_pass is None


@pytest.mark.slow
def test_the_full_pack_is_taken_apart_in_precedence_order_without_contact():
    cell = Cell.load(FULL_PACK)
    res, events, loop = run_sealed(cell, 0)
    assert loop.service.screw_pass is not None
    assert sorted(res["completed"]) == sorted(c.id for c in cell.components)
    assert res["failed"] == [] and res["collisions"] == 0
    first_start: dict[str, float] = {}
    end: dict[str, float] = {}
    for e in events:
        if e["kind"] == "task_start":
            first_start.setdefault(e["detail"].split(" ")[0], e["t"])
        elif e["kind"] == "task_end":
            end[e["detail"]] = e["t"]
    for module, screws in _screws_on_modules(cell).items():
        assert first_start[module] >= max(end[s] for s in screws), module
    workers = {e["robot"] for e in events if e["kind"] == "task_start"}
    assert workers == {r.name for r in cell.robots}
