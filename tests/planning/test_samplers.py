"""The GMM-informed samplers: rejection samples lie in Q, efficient samples map through FK into
Q and are valid, the uniform share is what is documented, an empty Q degrades to uniform."""

import numpy as np
import pytest
from ompl import base as ob

from takeapart.learning.region import RegionQ
from takeapart.planning.guidance import fallback_model, query_frames, region_for
from takeapart.planning.metrics import tcp_positions
from takeapart.planning.queries import build_scenes, pick_goal
from takeapart.planning.samplers import (
    DEFAULT_UNIFORM_SHARE,
    ESCALATE_EVERY,
    EfficientSampler,
    RejectionSampler,
    UniformSampler,
)
from takeapart.planning.validity import FastValidity
from takeapart.world.cell import Cell


@pytest.fixture(scope="module")
def setup():
    cell = Cell.load()
    r1, r2 = cell.robot("r1"), cell.robot("r2")
    comp = cell.component("cable_1")
    scenes = build_scenes(cell, "r1", target=comp, stage="pick")
    v = FastValidity(scenes.fast)
    q_s = r1.observation
    q_g = r1.ik.solve_sorted(pick_goal(comp), q_s)[0]
    frames = query_frames(
        cell, "r1", r1.kinematics.fk(q_s), r1.kinematics.fk(q_g), {"r2": r2.observation}
    )
    region = region_for(fallback_model(cell, "r1", "pick"), frames)
    space = ob.RealVectorStateSpace(6)
    return cell, r1, v, q_s, q_g, region, space


def test_rejection_samples_lie_in_q(setup):
    cell, r1, v, q_s, q_g, region, space = setup
    s = RejectionSampler(space, r1, region, np.random.default_rng(0))
    Q = np.concatenate([s._draw_informed() for _ in range(40)])
    assert len(Q) >= 10
    assert region.contains(tcp_positions(r1, Q, world=False)).all()
    assert np.all((Q >= r1.params.lower) & (Q <= r1.params.upper))
    # served through OMPL's interface: the informed share is in Q too
    state = ob.State(space)
    served = []
    for _ in range(60):
        s.sampleUniform(state)
        served.append([state[i] for i in range(6)])
    inside = region.contains(tcp_positions(r1, np.array(served), world=False))
    assert inside.sum() >= s.stats.informed  # every informed sample is in Q
    assert s.stats.informed + s.stats.uniform == s.stats.served == 60


def test_efficient_samples_map_into_q_and_are_valid(setup):
    cell, r1, v, q_s, q_g, region, space = setup
    s = EfficientSampler(space, r1, region, v, q_s, q_g, np.random.default_rng(1), batch=64)
    s._size = 64
    Q = np.concatenate([s._draw_informed() for _ in range(3)])
    assert len(Q) >= 100  # IK and validity keep most draws
    assert region.contains(tcp_positions(r1, Q, world=False)).all()
    assert v.valid(Q).all()
    # the orientation is the geodesic between start and goal TCP orientations at phase s
    P = tcp_positions(r1, Q, world=False)
    T, _ = s.poses(P)
    F = s.frame.fk.link_poses(Q)[:, 7]
    np.testing.assert_allclose(F[:, :3, :3], T[:, :3, :3], atol=1e-6)


def test_uniform_share_and_escalation(setup):
    cell, r1, v, q_s, q_g, region, space = setup
    s = EfficientSampler(space, r1, region, v, q_s, q_g, np.random.default_rng(2))
    n = ESCALATE_EVERY
    for _ in range(n):
        s.next_q()
    # first block: the documented 10 % (binomial, n = 50: generous bounds)
    assert s.stats.uniform <= 0.3 * n
    assert s.share() == pytest.approx(2 * DEFAULT_UNIFORM_SHARE)
    for _ in range(10 * n):
        s.next_q()
    assert s.share() == pytest.approx(0.5)


def test_unreachable_q_degrades_to_uniform(setup):
    cell, r1, v, q_s, q_g, region, space = setup
    far = RegionQ(np.ones(1), np.array([[5.0, 5.0, 5.0]]), np.eye(3)[None] * 1e-3, 7.8)
    for s in (
        RejectionSampler(space, r1, far, np.random.default_rng(3), max_empty_batches=3),
        EfficientSampler(space, r1, far, v, q_s, q_g, np.random.default_rng(3)),
    ):
        qs = np.array([s.next_q() for _ in range(30)])
        assert s.stats.exhausted
        assert s.stats.informed == 0 and s.stats.uniform == 30
        assert np.all((qs >= r1.params.lower) & (qs <= r1.params.upper))


def test_uniform_sampler_is_seeded(setup):
    cell, r1, v, q_s, q_g, region, space = setup
    a = UniformSampler(space, r1.params.lower, r1.params.upper, np.random.default_rng(7))
    b = UniformSampler(space, r1.params.lower, r1.params.upper, np.random.default_rng(7))
    np.testing.assert_array_equal(
        [a.next_q() for _ in range(5)], [b.next_q() for _ in range(5)]
    )
