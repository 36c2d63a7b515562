"""The fast paths change nothing but wall times: the default job with every fast path on
gives the results it gave before the speed work (recorded from `takeapart run --reproducible
--seed 0` on the commit before it, fixtures/before_results_gmm_seed0.json; recorded again at
7fcf262, when issue 15 changed the drop-off slots, the default drop-off areas and the held
parts' sphere cover: 6 of 6 done, 0 contacts, makespan 78.13 s against 78.43 s; recorded
again when issue 18 made completion perception's alone (the held part's detected size and
pose, the cameras' confirmation, the cable's look from the wrist camera) and issue 15 changed
the merge of partial views: 6 of 6, 0 contacts, makespan 79.27 s; edited when issue 16 named
the schedule: the old `schedule` timeline is `timeline`, `schedule` is "paper", `release`
its policy, and `idle_s` counts only the time joints moved, the rest unchanged from a run;
recorded again when issue 18 had small top faces looked at by the wrist camera too and the
confirmed parts' boxes refitted to the depth: 6 of 6, 0 contacts, makespan 81.46 s), and one
task of the loop gives the same results with every fast path off."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from takeapart.bench.loop import differences
from takeapart.fileio import to_json
from takeapart.runtime.fast import FastPaths
from takeapart.world.cell import Cell

BEFORE = Path(__file__).parent / "fixtures" / "before_results_gmm_seed0.json"


def test_differences_ignores_wall_times_only():
    a = {"wall_s": 1.0, "makespan_s": 2.0, "objects": [{"time_s": 1.0}], "speedup": 3.0}
    b = {"wall_s": 9.0, "makespan_s": 2.0, "objects": [{"time_s": 1.0}], "speedup": 1.0}
    assert differences(a, b) == []
    b["objects"][0]["time_s"] = 1.0 + 1e-12
    assert differences(a, b) == ["/objects[0]/time_s: 1.0 against 1.000000000001"]
    assert differences(a, {**a, "extra": 1}) == ["/extra: only in the second"]


@pytest.mark.slow
def test_one_task_with_and_without_the_fast_paths():
    from takeapart.loop import DisassemblyLoop

    out = []
    for fast in (FastPaths(), FastPaths.off()):
        loop = DisassemblyLoop(Cell.load(), "gmm", 0, count_planning_time=False, fast=fast)
        try:
            out.append(json.loads(to_json(loop.run(max_tasks=1))))
        finally:
            loop.close()
    assert differences(out[0], out[1]) == []
    assert out[0]["wall_parts_s"]["judge"] < out[1]["wall_parts_s"]["judge"]


@pytest.mark.slow
def test_the_default_job_gives_the_results_it_gave_before_the_speed_work():
    from takeapart.experiments.case3 import run_case3

    res, _, _ = run_case3(Cell.load(), "gmm", 0, count_planning_time=False, record=True)
    before = json.loads(BEFORE.read_text())
    assert differences(before, json.loads(to_json(res))) == []
    assert res["speedup"] == pytest.approx(res["makespan_s"] / res["loop_wall_s"])
