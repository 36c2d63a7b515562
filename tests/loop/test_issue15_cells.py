"""The whole job on the cells of issue 15's "Why" (tests/fixtures/cells): a base turned 30 deg
and moved back, a pack turned 90 deg and shifted, four and five modules, three robots that
each do work, and all of the first changes at once. Each must complete every object of its
cell model with 0 contacts in the simulated world. A run takes 2-4 minutes on 2 cores: slow
tests (`scripts/test.sh -m slow`).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from takeapart.loop import DisassemblyLoop
from takeapart.world.cell import Cell

CELLS = Path(__file__).parents[1] / "fixtures" / "cells"


def _run(name: str) -> tuple[Cell, dict]:
    cell = Cell.load(CELLS / f"{name}.yaml")
    loop = DisassemblyLoop(cell, planner="gmm", seed=0, count_planning_time=False, record=False)
    try:
        return cell, loop.run()
    finally:
        loop.close()


@pytest.mark.slow
@pytest.mark.parametrize(
    "name",
    ["base_turned", "pack_turned", "four_modules", "five_modules", "three_robots", "all_at_once"],
)
def test_every_object_is_done_with_no_contact(name: str) -> None:
    cell, res = _run(name)
    assert res["failed"] == []
    assert res["collisions"] == 0
    done = {o["cell_id"] for o in res["objects"] if o["status"] == "done"}
    assert done == {c.id for c in cell.components}
    if name == "three_robots":  # each robot takes a part
        workers = {o["robot"] for o in res["objects"] if o["status"] == "done"}
        assert workers == {r.name for r in cell.robots}
