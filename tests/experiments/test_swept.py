"""Swept volume on the 0.03 m grid (V = N_occ h^3) against analytic volumes."""

import numpy as np
import pytest

from takeapart.experiments.swept import (
    SweptSet,
    _mark,
    overlap_m3,
    run_swept_sets,
    swept_set,
)
from takeapart.world.cell import Cell


@pytest.fixture(scope="module")
def cell():
    return Cell.load()


def _count(a, b, r, h=0.03):
    a, b = np.atleast_2d(a).astype(float), np.atleast_2d(b).astype(float)
    r = np.atleast_1d(np.asarray(r, float))
    lo = np.floor((np.minimum(a, b).min(axis=0) - r.max()) / h).astype(np.int64) - 1
    hi = np.ceil((np.maximum(a, b).max(axis=0) + r.max()) / h).astype(np.int64) + 1
    grid = np.zeros(tuple(hi - lo + 1), dtype=np.uint8)
    _mark(a, b, r, lo, grid, h)
    return int(grid.sum())


def test_ball_and_capsule_volumes_match_their_formulas():
    h = 0.03
    r = 0.3
    ball = _count([0.011, 0.02, -0.013], [0.011, 0.02, -0.013], r, h) * h**3
    assert ball == pytest.approx(4 / 3 * np.pi * r**3, rel=0.03)
    # capsule: cylinder plus a ball, along a diagonal
    a, b, r = np.array([0.0, 0.0, 0.0]), np.array([0.6, 0.4, 0.3]), 0.12
    L = np.linalg.norm(b - a)
    cap = _count(a, b, r, h) * h**3
    assert cap == pytest.approx(np.pi * r**2 * L + 4 / 3 * np.pi * r**3, rel=0.05)


def test_a_robot_that_stands_still_sweeps_its_own_volume_and_motion_adds_to_it(cell):
    r = cell.robot("r1")
    still = swept_set(r, np.array([r.observation]))
    # the arm's capsules hold some tens of litres, far from nothing and far from a room
    assert 0.02 < still.volume_m3 < 0.3
    q2 = r.observation.copy()
    q2[0] += 0.8  # the shoulder pans: the whole arm sweeps an arc
    moved = swept_set(r, np.linspace(r.observation, q2, 200))
    assert moved.volume_m3 > 2 * still.volume_m3
    # the union contains both end poses
    end = swept_set(r, np.array([q2]))
    assert overlap_m3(moved, end) == pytest.approx(end.volume_m3)
    assert overlap_m3(moved, still) == pytest.approx(still.volume_m3)


def test_sampling_density_does_not_change_the_result_much(cell):
    r = cell.robot("r2")
    q2 = r.observation + np.array([0.5, -0.3, 0.4, 0.2, 0.3, 0.0])
    fine = swept_set(r, np.linspace(r.observation, q2, 600)).volume_m3
    coarse = swept_set(r, np.linspace(r.observation, q2, 150)).volume_m3
    assert coarse == pytest.approx(fine, rel=0.03)


def test_overlap_is_symmetric_and_bounded():
    k1 = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]])
    k2 = np.array([[2, 0, 0], [3, 0, 0], [-5, 7, 9]])
    a, b = SweptSet("a", k1), SweptSet("b", k2)
    assert overlap_m3(a, b) == overlap_m3(b, a) == pytest.approx(0.03**3)
    assert overlap_m3(a, SweptSet("c", np.zeros((0, 3), np.int64))) == 0.0
    assert a.volume_m3 == pytest.approx(3 * 0.03**3)


def test_run_swept_sets_counts_the_initial_pose_of_a_robot_that_never_moves(cell):
    sets = run_swept_sets(cell, [], {r.name: r.observation for r in cell.robots})
    assert set(sets) == {"r1", "r2"}
    assert all(s.volume_m3 > 0.02 for s in sets.values())
    # the two arms at their observation poses do not share a voxel
    assert overlap_m3(sets["r1"], sets["r2"]) == 0.0
