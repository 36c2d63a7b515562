"""The default job under the concurrent schedule (issue 16), on a world whose truth the loop
cannot read: every object done, no contact, both arms at work at once, the object-level
precedence kept (the busbar, held by the modules beside it, starts only after they are out),
and the robots sent to neighbouring places take turns (a region waited for is always freed)."""

from __future__ import annotations

import pytest

from takeapart.experiments.schedule import schedule_metrics
from takeapart.loop import DisassemblyLoop
from takeapart.sim.runtime import SimRuntime
from takeapart.world.cell import Cell


@pytest.mark.slow
def test_both_arms_work_at_once_in_precedence_order_without_contact():
    cell = Cell.load()
    rt = SimRuntime(cell, q0={r.name: r.observation for r in cell.robots})
    loop = DisassemblyLoop(cell, "gmm", 1, count_planning_time=False, runtime=rt,
                           schedule="concurrent", record=False)  # fmt: skip
    events: list[dict] = []  # the loop's events (a recorder would read the world for replays)
    loop._event = lambda robot, kind, detail: events.append(
        {"t": loop.ex.t, "robot": robot, "kind": kind, "detail": detail}
    )
    try:
        rt.seal()
        res = loop.run()
        rt._sealed = False
        metrics = schedule_metrics(loop.ex.records, [r.name for r in cell.robots],
                                   res["makespan_s"])  # fmt: skip
    finally:
        loop.close()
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
