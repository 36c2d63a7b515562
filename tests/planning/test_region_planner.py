"""Algorithm 1 as the paper has it: samples in Q, edges and shortcuts in Q, so the TCP path of
a GMM plan lies in Q; and the share-in-Q figure against an analytic case."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.learning.region import RegionQ
from takeapart.planning.metrics import fraction_in_region
from takeapart.planning.planner import plan_motion
from takeapart.planning.q_constraint import (
    ENTRY_MARGIN_M,
    RegionConstraint,
    TCPFrame,
    ellipsoid_distance,
)
from takeapart.planning.queries import build_scenes, place_goal, start_configuration
from takeapart.planning.reach import densify
from takeapart.planning.validity import FastValidity
from takeapart.world.cell import Cell


@pytest.fixture(scope="module")
def cell():
    return Cell.load()


def _ball(centre, radius, sigma=0.05):
    return RegionQ(np.ones(1), np.asarray(centre)[None], np.eye(3)[None] * sigma**2,
                   (radius / sigma) ** 2)  # fmt: skip


def test_share_in_q_on_a_base_rotation_matches_the_circle_geometry(cell):
    # only the base joint turns by theta: the TCP runs on a circle of radius rho about the
    # base z axis; Q is a ball of radius r about the start TCP, so the share in Q is
    # phi* / theta with chord 2 rho sin(phi* / 2) = r
    robot = cell.robot("r1")
    v = FastValidity(build_scenes(cell, "r1", None).fast)
    q0 = robot.observation.copy()
    theta = 1.2
    q1 = q0.copy()
    q1[0] += theta
    frame = TCPFrame(robot)
    p0 = frame.tcp(q0)[0]
    rho = float(np.linalg.norm(p0[:2]))
    r = 0.3
    share = fraction_in_region(robot, _ball(p0, r), np.stack([q0, q1]), v.R)
    phi = 2.0 * np.arcsin(r / (2.0 * rho))
    n = len(densify(np.stack([q0, q1]), v.R, 0.01))
    assert abs(share - phi / theta) <= 2.0 / n
    # a path entirely inside: 1; one entirely outside: 0
    assert fraction_in_region(robot, _ball(p0, 10.0), np.stack([q0, q1]), v.R) == 1.0
    assert fraction_in_region(robot, _ball(p0 + 5.0, 0.1), np.stack([q0, q1]), v.R) == 0.0


def _corridor(p_s, p_g, lift=0.35, k=25, sigma=0.06):
    """Q: a chain of balls along an arc from p_s to p_g raised by `lift` in the middle."""
    t = np.linspace(0.0, 1.0, k)[:, None]
    means = p_s + t * (p_g - p_s) + 4.0 * t * (1.0 - t) * np.array([0.0, 0.0, lift])
    return RegionQ(np.full(k, 1.0 / k), means, np.tile(np.eye(3) * sigma**2, (k, 1, 1)), 4.0)


@pytest.mark.parametrize("seed", [1, 2])
def test_gmm_path_stays_in_a_corridor_q(cell, seed):
    comp = cell.component("busbar_1")
    scenes = build_scenes(cell, "r1", None, target=comp, stage="place")
    v = FastValidity(scenes.fast)
    q_s = start_configuration(cell, "r1", "place", comp, v)
    T = place_goal(cell, comp)
    robot = cell.robot("r1")
    frame = TCPFrame(robot)
    p_s = frame.tcp(q_s)[0]
    q_g = robot.ik.solve_nearest(T, q_s)
    p_g = frame.tcp(q_g)[0]
    Q = _corridor(p_s, p_g)
    assert Q.contains(p_s) and Q.contains(p_g)
    res = plan_motion(cell, scenes, "r1", q_s, stage="place", T_goal=T, planner="gmm",
                      sampler="region", region=Q, seed=seed, time_limit_s=30.0,
                      exact_check=False)  # fmt: skip
    assert res.success, res.reason
    assert res.stats["q_constrained"] and not res.stats["q_relaxed"]
    # the raw and the simplified path: every densely sampled TCP point in Q
    assert res.in_q_raw == 1.0 and res.in_q_simplified == 1.0
    dense = densify(res.path, v.R, 0.005)
    assert Q.contains(frame.tcp(dense)).mean() > 0.99
    # the straight joint path between the ends leaves this corridor (so the check can fail)
    assert fraction_in_region(robot, Q, np.stack([q_s, res.path[-1]]), v.R) < 1.0
    # the efficient variant, same Q, is not held to it
    eff = plan_motion(cell, scenes, "r1", q_s, stage="place", T_goal=T, planner="gmm",
                      sampler="efficient", region=Q, seed=seed, exact_check=False)  # fmt: skip
    assert eff.success and eff.in_q_simplified < 1.0


def test_entry_balls_only_where_an_end_is_outside_q(cell):
    robot = cell.robot("r1")
    q0 = robot.observation.copy()
    q1 = q0.copy()
    q1[0] += 1.0
    frame = TCPFrame(robot)
    p0, p1 = frame.tcp(np.stack([q0, q1]))
    c = RegionConstraint(robot, _ball(p0, 0.2), q0, q1)
    assert c.radii[0] == 0.0
    # the goal ball reaches from p1 to Q: its radius is |p1 - p0| - 0.2 plus the margin
    assert c.radii[1] == pytest.approx(np.linalg.norm(p1 - p0) - 0.2 + ENTRY_MARGIN_M, abs=1e-9)
    assert c.contains(np.stack([q0, q1])).all()


@settings(max_examples=40, deadline=None)
@given(
    axes=st.lists(st.floats(0.05, 1.0), min_size=3, max_size=3),
    angles=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
    y=st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3),
)
def test_ellipsoid_distance_against_dense_surface_points(axes, angles, y):
    from scipy.spatial.transform import Rotation

    R = Rotation.from_euler("xyz", angles).as_matrix()
    cov = R @ np.diag(np.square(axes)) @ R.T
    mean = np.array([0.1, -0.2, 0.3])
    p = mean + np.asarray(y)
    d = ellipsoid_distance(p, mean, cov, 1.0)
    u, v = np.meshgrid(np.linspace(0, np.pi, 300), np.linspace(0, 2 * np.pi, 600))
    S = np.stack([np.sin(u) * np.cos(v), np.sin(u) * np.sin(v), np.cos(u)], -1).reshape(-1, 3)
    surf = mean + (S * np.asarray(axes)) @ R.T
    inside = (np.asarray(y) @ R / np.asarray(axes)) @ (np.asarray(y) @ R / np.asarray(axes)) <= 1
    if inside:
        assert d == 0.0
    else:
        dense = float(np.linalg.norm(surf - p, axis=1).min())
        assert d <= dense + 1e-9  # the exact distance is never above a surface point's
        assert dense - d <= 0.02 * max(axes)  # and the grid comes close to it
