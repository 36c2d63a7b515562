"""Analytic IK: FK o IK round trips, joint limits and the nearest solution."""

import numpy as np
import pytest

from takeapart.robots.ik import AnalyticIK
from takeapart.robots.kinematics import RobotKinematics
from takeapart.robots.tools import VACUUM_GRIPPER
from takeapart.robots.ur_params import UR10E
from takeapart.world.transforms import pose


@pytest.fixture(scope="module")
def solver():
    kin = RobotKinematics(UR10E, VACUUM_GRIPPER, pose((0.85, 0.0, 0.0), (0.0, 0.0, np.pi)))
    return AnalyticIK(kin)


def _pose_error(A, B):
    return max(np.abs(A[:3, 3] - B[:3, 3]).max(), np.abs(A[:3, :3] - B[:3, :3]).max())


def test_fk_ik_round_trip_1000_poses(solver, rng):
    kin = solver.kin
    worst = 0.0
    found_original = 0
    for _ in range(1000):
        q = rng.uniform(kin.lower, kin.upper)
        T = kin.fk(q)
        sols = solver.solve_all(T)
        assert len(sols) > 0
        assert np.all((sols >= kin.lower) & (sols <= kin.upper))
        for s in sols[rng.choice(len(sols), size=min(8, len(sols)), replace=False)]:
            worst = max(worst, _pose_error(kin.fk(s), T))
        nearest = solver.solve_nearest(T, q)
        if np.linalg.norm(nearest - q) < 1e-5:
            found_original += 1
    assert worst <= 1e-6
    # the configuration a pose came from is among the solutions (unless it sits on a singularity)
    assert found_original >= 995


def test_solve_all_covers_two_pi_shifts(solver):
    kin = solver.kin
    q = np.array([0.4, -1.0, 1.2, -1.5, 1.1, 0.3])
    sols = solver.solve_all(kin.fk(q))
    # the wrist 3 joint alone can be q or q - 2 pi within +-2 pi
    assert any(np.allclose(s, q) for s in sols)
    assert any(np.allclose(s, q - np.array([0, 0, 0, 0, 0, 2 * np.pi])) for s in sols)
    # the elbow is limited to +-pi: never shifted
    assert np.all(np.abs(sols[:, 2]) <= np.pi + 1e-12)


def test_nearest_solution_is_nearest(solver, rng):
    kin = solver.kin
    for _ in range(50):
        q = rng.uniform(kin.lower, kin.upper)
        ref = rng.uniform(kin.lower, kin.upper)
        T = kin.fk(q)
        best = solver.solve_nearest(T, ref)
        all_sols = solver.solve_all(T)
        d_best = np.linalg.norm(best - ref)
        assert d_best <= np.linalg.norm(all_sols - ref, axis=1).min() + 1e-9


def test_unreachable_pose_has_no_solution(solver):
    T = pose((5.0, 0.0, 0.5))
    assert solver.solve_all(T).shape == (0, 6)
    assert solver.solve_nearest(T, np.zeros(6)) is None
