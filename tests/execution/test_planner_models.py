"""The loop's planner finds its models where the run was told to look: `--models DIR`
(TAKEAPART_MODELS) first, then the packaged ones, as `check_models` found them before the run
(the planner used to read the packaged store alone, so a run's --models went unused)."""

from __future__ import annotations

import numpy as np
import pytest

from takeapart.execution.records import PlanRequest
from takeapart.execution.replanner import make_planner
from takeapart.learning.store import MODELS_ENV, ModelFileError
from takeapart.planning.learned_goal import store_scorer
from takeapart.planning.queries import build_scenes, pick_goal
from takeapart.world.cell import Cell


@pytest.fixture(scope="module")
def query():
    cell = Cell.load()
    r = cell.robot("r1")
    comp = cell.component("cable_1")
    scenes = build_scenes(cell, "r1", target=comp, stage="pick")
    q_goal = r.ik.solve_nearest(pick_goal(comp), r.observation)
    return cell, scenes, PlanRequest("r1", r.observation, q_goal, replan=False, stage="pick")


def test_the_planner_reads_the_models_folder_first(tmp_path, monkeypatch, query) -> None:
    cell, scenes, req = query
    plan = make_planner(cell, "gmm", seed=1)
    traj, why = plan(req, scenes.fast, scenes.exact)  # the packaged model
    assert traj is not None, why
    (tmp_path / "r1.pick.tpgmm.json").write_text("{ truncated")  # r1's own model, unusable
    monkeypatch.setenv(MODELS_ENV, str(tmp_path))
    with pytest.raises(ModelFileError, match=r"r1\.pick\.tpgmm\.json: file: not valid JSON"):
        plan(req, scenes.fast, scenes.exact)
    with pytest.raises(ModelFileError, match="not valid JSON"):
        store_scorer(cell, "r1", "pick")
    # the default planner samples uniformly and reads no model
    traj, why = make_planner(cell, "default", seed=1)(req, scenes.fast, scenes.exact)
    assert traj is not None and np.isfinite(traj.q).all(), why
