"""The default job under the concurrent schedule (issue 16), on a world whose truth the loop
cannot read: every object done, no contact, both arms at work at once, the object-level
precedence kept (the busbar, held by the modules beside it, starts only after they are out),
and the robots sent to neighbouring places take turns (a region waited for is always freed)."""

from __future__ import annotations

import pytest

from takeapart.experiments.schedule import schedule_metrics
from takeapart.world.cell import Cell

from .cells import run_sealed


@pytest.mark.slow
def test_both_arms_work_at_once_in_precedence_order_without_contact():
    cell = Cell.load()
    res, events, loop = run_sealed(cell, 1)  # events: a recorder would read the world
    metrics = schedule_metrics(loop.ex.records, [r.name for r in cell.robots],
                               res["makespan_s"])  # fmt: skip
    assert res["schedule"] == "concurrent"
    assert sorted(res["completed"]) == sorted(c.id for c in cell.components if c.enabled)
    assert res["failed"] == [] and res["collisions"] == 0
    assert metrics["concurrent_motion_s"] > 5.0
    starts = [e for e in events if e["kind"] == "task_start"]
    ends = {}
    for e in events:
        if e["kind"] == "task_end":
            ends[e["detail"]] = e["t"]
    busbar = [e["t"] for e in starts if e["detail"].startswith("busbar_1 ")]
    assert busbar and min(busbar) >= max(ends["leaf_cell_1"], ends["leaf_cell_2"])
    assert {e["robot"] for e in starts} == {r.name for r in cell.robots}
    waits = [e for e in events if e["kind"] == "region_wait"]
    frees = [e for e in events if e["kind"] == "region_free"]
    assert len(waits) == len(frees) >= 1
