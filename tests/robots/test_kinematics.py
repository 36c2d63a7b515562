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


# Rounding bound for the singular values of a computed Jacobian: the SVD is backward stable
# and each entry of J carries a few ulps of error from the FK chain, so a singular value that
# is zero in exact arithmetic comes out below about n * eps * sigma_max. 1e3 * eps (2.2e-13)
# leaves a margin of ~30 over n * eps for n = 6 and is still 7 orders of magnitude below the
# 1e-6 that separates "rank deficient" from "poorly conditioned" here.
ROUNDING = 1e3 * np.finfo(float).eps


def _singular_values(kin, q):
    return np.linalg.svd(kin.jacobian(q), compute_uv=False)


@pytest.mark.parametrize(
    "q",
    [
        np.array([0.3, -1.2, 1.4, -0.7, 0.0, 0.5]),  # q5 = 0: wrist 1 and wrist 3 axes align
        np.array([-2.0, -0.4, 2.1, 1.3, np.pi, -1.0]),  # q5 = pi: the same, flipped
    ],
)
def test_wrist_singularity(kin, q):
    """At q5 in {0, pi} the Jacobian loses exactly one rank (theory: the wrist singularity
    of a UR arm removes one direction): one singular value is rounding-level relative to
    sigma_max, the other five are well away from zero."""
    s = _singular_values(kin, q)
    assert s[-1] / s[0] < ROUNDING
    assert s[-2] / s[0] > 1e-3
    assert np.linalg.matrix_rank(kin.jacobian(q)) == 5  # numpy's tol: sigma_max * 6 * eps
    m = kin.manipulability(q)
    # w = prod(sigma): at most rounding relative to sigma_max^6, and cond = (s_max/s_min)^2
    assert m.yoshikawa <= ROUNDING * s[0] ** 6
    assert m.condition_number > ROUNDING**-2 or m.condition_number == np.inf
    assert m.condition_number > 1e12  # sigma_min / sigma_max < 1e-6


def test_regular_configuration_has_full_rank(kin):
    q = np.array([0.3, -1.2, 1.4, -0.7, 1.2, 0.5])
    s = _singular_values(kin, q)
    assert np.linalg.matrix_rank(kin.jacobian(q)) == 6
    m = kin.manipulability(q)
    assert m.yoshikawa == pytest.approx(float(np.prod(s)), rel=1e-12)
    assert m.condition_number == pytest.approx((s[0] / s[-1]) ** 2, rel=1e-12)
    assert m.condition_number < 1e4


def test_manipulability_near_singularity_is_continuous(kin):
    """Approaching q5 = 0, sigma_min falls linearly with q5 (the wrist singularity is a simple
    one), so w(q5) / w(2 q5) tends to 1/2; the old det-based formula broke this below
    q5 ~ 1e-4 (its rounding floor is ~1e-8 relative)."""
    base = np.array([0.3, -1.2, 1.4, -0.7, 0.0, 0.5])
    for eps5 in (1e-3, 1e-5, 1e-7):
        a, b = base.copy(), base.copy()
        a[4], b[4] = eps5, 2 * eps5
        ratio = kin.manipulability(a).yoshikawa / kin.manipulability(b).yoshikawa
        assert ratio == pytest.approx(0.5, rel=1e-3)


def test_manipulability_of_known_matrix():
    J = np.diag([1.0, 2.0, 3.0, 1.0, 1.0, 0.5])
    m = manipulability_of(J)
    assert m.yoshikawa == pytest.approx(3.0)  # sqrt(det(J J^T)) = |det J|
    assert m.condition_number == pytest.approx(9.0 / 0.25)
