"""The exact planning scene asks coal only about pairs whose bounding spheres can beat the
best distance so far: the same distances and the same nearest pairs as asking every pair,
for random configurations of both arms, a held part and an occupancy map."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import takeapart.planning.scene as scene_module
from takeapart.planning.scene import PlanningScene
from takeapart.world.cell import Cell


@pytest.fixture(scope="module")
def cell():
    return Cell.load()


def _summary(d):
    pairs = [(p.kind, p.a, p.b, p.distance) for p in (d.nearest, d.nearest_env, d.nearest_robot)
             if p is not None]  # fmt: skip
    return (d.d_env, d.d_self, d.d_robot, pairs)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 100_000), held=st.booleans(), eps=st.sampled_from([0.15, 0.5]))
def test_pruned_queries_answer_as_every_pair(cell, seed, held, eps):
    rng = np.random.default_rng(seed)
    r1, r2 = cell.robot("r1"), cell.robot("r2")
    scene = PlanningScene(cell, "r1")
    scene.set_occupancy(rng.uniform((-0.6, -0.4, 0.8), (0.6, 0.4, 1.2), (40, 3)))
    scene.set_joint_state("r2", r2.observation + rng.uniform(-1.0, 1.0, 6))
    if held:
        scene.attach("part", np.array([0.2, 0.1, 0.05]), np.eye(4))
    q = r1.observation + rng.uniform(-1.2, 1.2, 6)
    pruned = (_summary(scene.distances(q)), scene.pairs_within(q, eps))
    slack = scene_module.PRUNE_SLACK_M
    scene_module.PRUNE_SLACK_M = np.inf  # no pair is left out
    try:
        every = (_summary(scene.distances(q)), scene.pairs_within(q, eps))
    finally:
        scene_module.PRUNE_SLACK_M = slack
    assert pruned[0] == every[0]
    key = [(p.kind, p.a, p.b, p.distance) for p in pruned[1]]
    assert key == [(p.kind, p.a, p.b, p.distance) for p in every[1]]


def test_pruning_skips_pairs(cell, monkeypatch):
    """Far from everything, most pairs are left out (else the test above proves little)."""
    calls = {"n": 0}
    scene = PlanningScene(cell, "r1")
    dist = scene._dist

    def counting(*a):
        calls["n"] += 1
        return dist(*a)

    monkeypatch.setattr(scene, "_dist", counting)
    scene.distances(cell.robot("r1").observation)
    pruned = calls["n"]
    monkeypatch.setattr(scene_module, "PRUNE_SLACK_M", np.inf)
    calls["n"] = 0
    scene.distances(cell.robot("r1").observation)
    assert pruned < 0.7 * calls["n"]
