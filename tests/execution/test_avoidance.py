"""avoid_collision (eqs. 8-9) against rotations worked by hand."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.execution.avoidance import dls_joint_velocity, rodrigues, steer, steering_angle
from takeapart.robots.kinematics import RobotKinematics
from takeapart.robots.tools import VACUUM_GRIPPER
from takeapart.robots.ur_params import UR10E


def test_rodrigues_by_hand():
    # y rotated 90 degrees about z is -x; 30 degrees about z gives (-1/2, sqrt(3)/2, 0)
    np.testing.assert_allclose(rodrigues([0, 1, 0], [0, 0, 1], np.pi / 2), [-1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(
        rodrigues([0, 1, 0], [0, 0, 1], np.pi / 6), [-0.5, np.sqrt(3) / 2, 0], atol=1e-15
    )
    # about the x axis by 90 degrees: z -> -y
    np.testing.assert_allclose(rodrigues([0, 0, 2], [1, 0, 0], np.pi / 2), [0, -2, 0], atol=1e-15)


def test_theta_and_phi_by_hand():
    c = np.array([1.0, 0.0, 0.0])
    assert steering_angle(c, np.array([1.0, 0.0, 0.0])) == pytest.approx((0.0, np.pi / 2))
    assert steering_angle(c, np.array([1.0, 1.0, 0.0])) == pytest.approx((np.pi / 4, np.pi / 4))
    assert steering_angle(c, np.array([0.0, 1.0, 0.0])) == pytest.approx((np.pi / 2, 0.0))


def test_worked_example_45_degrees():
    # c along x, v at 45 degrees in the xy plane: k = c x v = +z, phi = 45 degrees,
    # so v is turned to point along +y (perpendicular to c), keeping its speed
    s = steer(np.array([1.0, 1.0, 0.0]), np.array([[0.6, 0.0, 0.0], [0.4, 0.0, 0.0]]))
    assert s.mode == "rotate"
    np.testing.assert_allclose(s.c, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(s.v_out, [0.0, np.sqrt(2), 0.0], atol=1e-12)


def test_head_on_gets_the_largest_correction_tangential_the_smallest():
    c = np.array([[1.0, 0.0, 0.0]])
    angles = []
    for theta in np.linspace(0.0, np.pi / 2, 7):
        v = np.array([np.cos(theta), np.sin(theta), 0.0])
        s = steer(v, c)
        turned = np.arccos(np.clip(np.dot(s.v_out, v) / np.linalg.norm(s.v_out), -1, 1))
        angles.append(turned)
        assert np.dot(s.v_out, c[0]) == pytest.approx(0.0, abs=1e-9)  # ends perpendicular to c
    assert angles[0] == pytest.approx(np.pi / 2)
    assert angles[-1] == pytest.approx(0.0, abs=1e-9)
    assert all(a >= b for a, b in zip(angles, angles[1:], strict=False))


def test_moving_away_is_left_alone_and_standing_still_retreats():
    s = steer(np.array([-1.0, 0.2, 0.0]), np.array([[1.0, 0.0, 0.0]]))
    assert s.mode == "none"
    np.testing.assert_allclose(s.v_out, s.v_in)
    s = steer(np.zeros(3), np.array([[0.0, 0.0, -1.0]]), retreat_speed=0.2)
    assert s.mode == "retreat"
    np.testing.assert_allclose(s.v_out, [0.0, 0.0, 0.2])


@given(
    st.lists(st.floats(-1, 1), min_size=3, max_size=3),
    st.lists(st.floats(-1, 1), min_size=3, max_size=3),
)
@settings(max_examples=200, deadline=None)
def test_steering_never_approaches_faster_and_keeps_speed(v, c):
    v, c = np.array(v), np.array(c)
    if np.linalg.norm(v) < 1e-3 or np.linalg.norm(c) < 1e-3:
        return
    s = steer(v, c[None])
    assert np.linalg.norm(s.v_out) == pytest.approx(np.linalg.norm(v), rel=1e-9)
    c_hat = c / np.linalg.norm(c)
    # the approach speed towards the obstacle never increases, and ends <= 0
    assert np.dot(s.v_out, c_hat) <= max(np.dot(v, c_hat), 0.0) + 1e-9
    assert np.dot(s.v_out, c_hat) <= 1e-9


def test_steered_velocity_increases_separation_from_a_head_on_obstacle():
    # a point obstacle straight ahead of a TCP moving at 0.2 m/s: unsteered the gap closes,
    # steered (re-evaluated each step, as the monitor does) the gap never shrinks
    obstacle = np.array([0.5, 0.0, 0.0])
    p, v = np.zeros(3), np.array([0.2, 0.0, 0.0])
    d0 = np.linalg.norm(obstacle - p)
    for _ in range(50):
        s = steer(v, (obstacle - p)[None])
        p = p + 0.01 * s.v_out
    assert np.linalg.norm(obstacle - p) >= d0 - 1e-9
    assert np.linalg.norm(obstacle - np.array([0.1, 0, 0])) < d0  # the unsteered motion


def test_dls_tracks_a_twist_and_respects_limits(rng):
    kin = RobotKinematics(UR10E, VACUUM_GRIPPER)
    q = np.array([0.3, -1.2, 1.4, -0.7, 1.2, 0.5])
    J = kin.jacobian(q)
    twist = np.array([0.1, -0.05, 0.02, 0.0, 0.0, 0.0])
    qd = dls_joint_velocity(J, twist, damping=1e-3)
    np.testing.assert_allclose(J @ qd, twist, atol=1e-5)
    big = dls_joint_velocity(J, 100 * twist, v_max=UR10E.velocity_limits)
    assert np.all(np.abs(big) <= UR10E.velocity_limits + 1e-12)
    # near the wrist singularity the damped solution stays bounded
    Js = kin.jacobian(np.array([0.3, -1.2, 1.4, -0.7, 1e-6, 0.5]))
    qs = dls_joint_velocity(Js, np.array([0, 0, 0, 0.5, 0.0, 0.0]), damping=0.05)
    assert np.all(np.isfinite(qs)) and np.linalg.norm(qs) < 50
