"""FK, Jacobian and manipulability against hand-worked UR10e poses and independent code."""

import numpy as np
import pytest
import ur_analytic_ik

from takeapart.robots.kinematics import RobotKinematics, manipulability_of
from takeapart.robots.tools import THREE_FINGER_GRIPPER, VACUUM_GRIPPER
from takeapart.robots.ur_params import UR10E, dh_forward_kinematics
from takeapart.world.transforms import pose


@pytest.fixture(scope="module")
def kin():
    return RobotKinematics(UR10E, THREE_FINGER_GRIPPER)


def test_zero_configuration_flange_by_hand(kin):
    # q = 0: the arm lies along -x of the base; flange at (a2 + a3, -(d4 + d6), d1 - d5)
    T = kin.frame_pose(np.zeros(6), "flange")
    np.testing.assert_allclose(T[:3, 3], [-1.18425, -0.2907, 0.06085], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-12)


def test_upright_configuration_by_hand(kin):
    # upper arm and forearm vertical, wrist 1 turned back: flange at height d1 + |a2| + |a3| + d5
    q = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
    T = kin.frame_pose(q, "flange")
    np.testing.assert_allclose(T[:3, 3], [0.0, -0.2907, 1.4848], atol=1e-12)
    np.testing.assert_allclose(T[:3, 2], [0.0, -1.0, 0.0], atol=1e-12)
    # the TCP is 0.22 m out along the flange's z axis
    np.testing.assert_allclose(kin.fk(q)[:3, 3], [0.0, -0.5107, 1.4848], atol=1e-12)


def test_fk_matches_dh_product_and_ur_analytic_ik(kin, rng):
    for _ in range(200):
        q = rng.uniform(kin.lower, kin.upper)
        T = kin.frame_pose(q, "flange")
        np.testing.assert_allclose(T, dh_forward_kinematics(UR10E, q), atol=1e-12)
        np.testing.assert_allclose(T, ur_analytic_ik.ur10e.forward_kinematics(*q), atol=1e-12)


def test_base_placement_moves_every_frame(rng):
    T_world_base = pose((0.85, 0.1, 0.2), (0.0, 0.0, np.pi))
    placed = RobotKinematics(UR10E, VACUUM_GRIPPER, T_world_base)
    local = RobotKinematics(UR10E, VACUUM_GRIPPER)
    q = rng.uniform(-np.pi, np.pi, 6)
    np.testing.assert_allclose(placed.fk(q), T_world_base @ local.fk(q), atol=1e-12)
    np.testing.assert_allclose(placed.link_poses(q), T_world_base @ local.link_poses(q), atol=1e-12)


def _rotation_log(R):
    angle = np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))
    if angle < 1e-12:
        return np.zeros(3)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return w * angle / (2 * np.sin(angle))


def test_jacobian_against_finite_differences(kin, rng):
    h = 1e-6
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 6)
        J = kin.jacobian(q)
        T0 = kin.fk(q)
        for i in range(6):
            dq = np.zeros(6)
            dq[i] = h
            Tp, Tm = kin.fk(q + dq), kin.fk(q - dq)
            v = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
            w = _rotation_log(Tp[:3, :3] @ Tm[:3, :3].T) / (2 * h)
            np.testing.assert_allclose(J[:3, i], v, atol=1e-6)
            np.testing.assert_allclose(J[3:, i], w, atol=1e-6)
        assert np.allclose(T0, kin.fk(q))


def test_wrist_singularity(kin):
    # q5 = 0 lines up wrist 1's and wrist 3's axes: the Jacobian loses rank
    q = np.array([0.3, -1.2, 1.4, -0.7, 0.0, 0.5])
    m = kin.manipulability(q)
    regular = kin.manipulability(np.array([0.3, -1.2, 1.4, -0.7, 1.2, 0.5]))
    # w = sqrt(det J J^T) is linear in q5 near the singularity (about 0.29 q5 here); at
    # q5 = 0 what is left is the rounding of a 6x6 determinant, which depends on the LAPACK
    # build (2e-9 with some, below 1e-9 with others): bound it relative to a regular pose
    assert m.yoshikawa < 1e-6 * regular.yoshikawa
    assert m.condition_number > 1e12
    assert regular.yoshikawa > 1e-3
    assert regular.condition_number < 1e4


def test_manipulability_of_known_matrix():
    J = np.diag([1.0, 2.0, 3.0, 1.0, 1.0, 0.5])
    m = manipulability_of(J)
    assert m.yoshikawa == pytest.approx(3.0)  # sqrt(det(J J^T)) = |det J|
    assert m.condition_number == pytest.approx(9.0 / 0.25)
