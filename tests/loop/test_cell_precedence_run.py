"""A relation by id in the cell file, kept by the main job (issue 16): the built-in cell with
the high-voltage interlock first (`{first: service_plug_1, then: [leaf_cell_1, leaf_cell_2,
leaf_cell_3]}`), which the table alone does not ask for (Table I puts the modules, priority 2,
before the plug, 3). Under the concurrent schedule the vacuum arm would start on a module at
once; with the relation no module task starts before the plug's task has ended. Checked from
the run's events, on a sealed world, through the cell ids the loop matched."""

from __future__ import annotations

import pytest
import yaml

from takeapart.config.schema import DEFAULT_CELL, parse_cell
from takeapart.world.cell import Cell

from .cells import run_sealed

MODULES = ["leaf_cell_1", "leaf_cell_2", "leaf_cell_3"]


@pytest.mark.slow
def test_no_module_starts_before_the_interlock_is_out():
    data = yaml.safe_load(DEFAULT_CELL.read_text(encoding="utf-8"))
    data["precedence"] = [{"first": "service_plug_1", "then": MODULES}]
    cell = Cell(parse_cell(data, "interlock.yaml"), source="interlock.yaml")
    res, events, _ = run_sealed(cell, 1)
    assert sorted(res["completed"]) == sorted(c.id for c in cell.components)
    assert res["failed"] == [] and res["collisions"] == 0
    cell_id = {o["id"]: o["cell_id"] for o in res["objects"]}
    assert set(cell_id.values()) == {c.id for c in cell.components}
    start: dict[str, float] = {}
    end: dict[str, float] = {}
    for e in events:
        if e["kind"] == "task_start":
            start.setdefault(cell_id[e["detail"].split(" ")[0]], e["t"])
        elif e["kind"] == "task_end":
            end[cell_id[e["detail"]]] = e["t"]
    assert min(start[m] for m in MODULES) >= end["service_plug_1"] > 0.0
