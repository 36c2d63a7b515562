"""State and edge validity: the certificate's bounds hold, edges through obstacles are refused,
accepted edges are clear when sampled densely (fast scene) and exactly (coal)."""

import numpy as np
import pytest

from takeapart.planning.queries import build_scenes
from takeapart.planning.validity import (
    FastValidity,
    densify,
    exact_path_clearance,
    joint_reach_bounds,
)
from takeapart.world.cell import Cell


@pytest.fixture(scope="module")
def cell():
    return Cell.load()


@pytest.fixture(scope="module")
def pick(cell):
    return build_scenes(cell, "r1", target=cell.component("cable_1"), stage="pick")


@pytest.fixture(scope="module")
def place(cell):
    return build_scenes(cell, "r2", target=cell.component("leaf_cell_1"), stage="place")


def _near_observation(cell, robot, n, rng, spread=0.6):
    return cell.robot(robot).observation + rng.normal(0.0, spread, (n, 6))


def test_group_minimum_is_the_scene_total(cell, pick, place):
    rng = np.random.default_rng(0)
    Q = _near_observation(cell, "r1", 64, rng)
    v = FastValidity(pick.fast)
    tot, G, _ = v.distances(Q)
    np.testing.assert_allclose(tot, pick.fast.distances_batch(Q).d_total)
    np.testing.assert_allclose(G.min(axis=1), tot, atol=1e-12)
    # holding a part: the part's distances to the arm are split by link, same minimum
    v2 = FastValidity(place.fast)
    Q2 = _near_observation(cell, "r2", 64, rng)
    tot2, G2, _ = v2.distances(Q2)
    np.testing.assert_allclose(tot2, place.fast.distances_batch(Q2).d_total)
    np.testing.assert_allclose(G2.min(axis=1), tot2, atol=1e-9)


def test_reach_bounds_bound_every_point_motion(cell, place):
    """B(dq) = sum R_j |dq_j| bounds the motion of every sphere centre and capsule end of the
    arm and of the held part's spheres, for small and large joint steps."""
    v = FastValidity(place.fast)
    R = joint_reach_bounds(place.fast)
    np.testing.assert_allclose(R, v.R)
    rng = np.random.default_rng(2)
    arm = place.fast.own
    for scale in (0.01, 0.3):
        Q = _near_observation(cell, "r2", 200, rng, spread=1.5)
        dQ = rng.normal(0.0, scale, Q.shape)
        a, b = arm.geometry(Q), arm.geometry(Q + dQ)
        bound = np.abs(dQ) @ R
        for key in ("a", "b", "s", "h"):
            moved = np.linalg.norm(b[key] - a[key], axis=2).max(axis=1)
            assert np.all(moved <= bound + 1e-9), key


def test_local_reach_bounds_the_motion_from_a_state(cell, place):
    """From a state with local reach r, a straight step moves no point by more than the
    local bound rho (exp(S) - 1) / S, nor by more than the global one."""
    v = FastValidity(place.fast)
    arm = place.fast.own
    g = arm.robot.geometry
    rng = np.random.default_rng(7)
    Q = _near_observation(cell, "r2", 100, rng, spread=1.5)
    _, _, r = v.distances(Q)
    assert np.all(r <= v.R + 1e-12) and np.all(r > 0)
    # r against a direct numpy evaluation at one state
    P = arm.robot.kinematics.link_poses(Q[0])
    c, rad = g.spheres_world(P)
    for j in range(1, 7):
        o, z = P[j][:3, 3], P[j][:3, 2]
        d = c[g.spheres.link_index >= j] - o
        perp = np.linalg.norm(d - np.outer(d @ z, z), axis=1) + rad[g.spheres.link_index >= j]
        assert r[0, j - 1] >= perp.max() - 1e-9
    for scale in (0.02, 0.3):
        dQ = rng.normal(0.0, scale, Q.shape)
        a, b = arm.geometry(Q), arm.geometry(Q + dQ)
        adq = np.abs(dQ)
        S = adq.sum(axis=1)
        rho = (r * adq).sum(axis=1)
        local = rho * np.expm1(S) / S
        moved = np.max([np.linalg.norm(b[k] - a[k], axis=2).max(axis=1) for k in "absh"], axis=0)
        assert np.all(moved <= np.minimum(local, adq @ v.R) + 1e-9)


def test_compiled_cover_matches_the_numpy_reach(cell, pick):
    from takeapart.planning import certify_kernels

    v = FastValidity(pick.fast)
    rng = np.random.default_rng(8)
    Q = _near_observation(cell, "r1", 40, rng)
    _, G, r = v.distances(Q)
    m = G - v.d_min
    adq = np.abs(rng.normal(0.0, 0.5, (20, 6)))
    expect = (v.reach(m[:20], r[:20], adq) + v.reach(m[20:], r[20:], adq)).min(axis=1)
    got = np.empty(20)
    certify_kernels.cover(m[:20], r[:20], m[20:], r[20:], adq, v.W, v._mask_local, got)
    np.testing.assert_allclose(got, expect, rtol=1e-12)


def test_edge_through_the_other_robot_is_refused(cell, pick):
    v = FastValidity(pick.fast)
    r1 = cell.robot("r1")
    rng = np.random.default_rng(3)
    found = 0
    for _ in range(400):
        qa, qb = r1.observation + rng.normal(0.0, 1.0, (2, 6))
        if not (v.is_valid(qa) and v.is_valid(qb)):
            continue
        t = np.linspace(0.0, 1.0, 201)[:, None]
        dense = qa + t * (qb - qa)
        if (pick.fast.distances_batch(dense).d_total < v.d_min - 0.02).any():
            assert not v.check_edge(qa, qb)
            found += 1
        if found >= 5:
            break
    assert found >= 3


def test_accepted_edges_are_clear_densely_fast_and_exact(cell, pick):
    v = FastValidity(pick.fast)
    r1 = cell.robot("r1")
    rng = np.random.default_rng(4)
    accepted = []
    for _ in range(300):
        qa, qb = r1.observation + rng.normal(0.0, 0.8, (2, 6))
        if v.check_edge(qa, qb):
            accepted.append((qa, qb))
        if len(accepted) >= 12:
            break
    assert len(accepted) >= 8
    slack = 0.5 * v.resolution_m + 1e-9
    for qa, qb in accepted:
        dense = densify(np.stack([qa, qb]), v.R, 0.002)
        assert pick.fast.distances_batch(dense).d_total.min() >= v.d_min - slack
    for qa, qb in accepted[:3]:
        chk = exact_path_clearance(pick.exact, np.stack([qa, qb]), v.R, step_m=0.02)
        assert chk.min_clearance_m >= v.d_min - slack, chk


def test_batched_path_check_matches_single_edges(cell, pick):
    v = FastValidity(pick.fast)
    rng = np.random.default_rng(5)
    P = cell.robot("r1").observation + np.cumsum(rng.normal(0.0, 0.4, (12, 6)), axis=0)
    single = [v.check_edge(P[i], P[i + 1]) for i in range(len(P) - 1)]
    v.clear_cache()
    batched = v.check_edges(P[:-1], P[1:])
    assert list(batched) == single
    ok, first = v.check_path(P)
    assert ok == all(single)
    assert first == (-1 if all(single) else single.index(False))
