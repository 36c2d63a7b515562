"""The controller: tracking, velocity commands and stops within the acceleration limit."""

import numpy as np
import pytest

from takeapart.execution.controller import JointController, Mode
from takeapart.execution.trajectory import JointTrajectory
from takeapart.robots.ur_params import UR10E


def _ctl(q0=None):
    q0 = np.zeros(6) if q0 is None else q0
    return JointController(
        q0, UR10E.lower, UR10E.upper, UR10E.velocity_limits, UR10E.acceleration_limits, 125.0
    )


def _ramp(duration=2.0, dq=1.0):
    t = np.arange(0, duration + 1e-9, 0.008)
    s = 0.5 - 0.5 * np.cos(np.pi * t / duration)  # smooth 0 -> 1
    q = np.outer(s, np.full(6, dq))
    return JointTrajectory.from_positions(t, q)


def test_follows_the_trajectory_and_finishes():
    ctl = _ctl()
    traj = _ramp()
    ctl.follow(traj)
    qs = []
    while ctl.moving:
        qs.append(ctl.step().q)
    assert ctl.finished and ctl.mode == Mode.IDLE
    np.testing.assert_allclose(qs[-1], traj.q[-1], atol=1e-12)
    assert len(qs) == pytest.approx(traj.duration / ctl.dt, abs=1)
    with pytest.raises(ValueError):
        ctl.follow(_ramp())  # does not start where the robot is


def test_controlled_stop_respects_the_acceleration_limit_and_keeps_direction():
    ctl = _ctl()
    ctl.follow(_ramp(2.0, 1.5))
    for _ in range(125):  # mid-motion, near peak speed
        ctl.step()
    qd0, q0 = ctl.qd.copy(), ctl.q.copy()
    t_stop = ctl.stop()
    assert ctl.mode == Mode.STOPPING
    prev = qd0
    n = 0
    while ctl.moving:
        st = ctl.step()
        acc = np.abs(st.qd - prev) / ctl.dt
        assert np.all(acc <= UR10E.acceleration_limits * (1 + 1e-9))
        prev = st.qd
        n += 1
    assert n * ctl.dt <= t_stop + ctl.dt + 1e-9
    moved = ctl.q - q0
    cosang = moved @ qd0 / (np.linalg.norm(moved) * np.linalg.norm(qd0))
    assert cosang == pytest.approx(1.0, abs=1e-9)  # braked along the path's direction
    np.testing.assert_allclose(ctl.qd, 0.0)


def test_halt_brakes_harder_and_starts_in_the_same_cycle():
    a, b = _ctl(), _ctl()
    for c in (a, b):
        c.follow(_ramp(2.0, 1.5))
        for _ in range(125):
            c.step()
    t_soft, t_hard = a.stop(), b.halt()
    assert b.mode == Mode.STOPPING
    assert t_hard == pytest.approx(t_soft / b.halt_factor)


def test_velocity_command_ramps_within_limits():
    ctl = _ctl(np.array([0.0, -1.5, 1.5, -1.5, -1.5, 0.0]))
    ctl.command_velocity(np.full(6, 10.0))  # far beyond the speed limits
    prev = np.zeros(6)
    for _ in range(60):  # 0.48 s: up to speed, and still inside the joint ranges
        st = ctl.step()
        assert np.all(np.abs(st.qd - prev) <= UR10E.acceleration_limits * ctl.dt + 1e-12)
        assert np.all(np.abs(st.qd) <= UR10E.velocity_limits + 1e-12)
        prev = st.qd
    # the command was scaled as a whole to the slowest joint's limit: its direction is kept
    np.testing.assert_allclose(ctl._qd_cmd, np.full(6, UR10E.velocity_limits.min()))


def test_speed_override_runs_the_same_path_slower_with_bounded_acceleration():
    ctl = _ctl()
    traj = _ramp(duration=2.0, dq=1.0)
    ctl.speed = ctl.speed_target = 0.5
    ctl.follow(traj)
    qs, qds = [], []
    while ctl.moving:
        st = ctl.step()
        qs.append(st.q)
        qds.append(st.qd)
    # half speed: twice the time, the same end, half the velocities of the path
    assert len(qs) == pytest.approx(2 * traj.duration / ctl.dt, abs=2)
    np.testing.assert_allclose(qs[-1], traj.q[-1], atol=1e-12)
    assert np.max(np.abs(qds)) == pytest.approx(0.5 * np.max(np.abs(traj.qd)), rel=0.02)
    # a change of the target is followed at `speed_rate`: no velocity jump
    ctl2 = _ctl()
    ctl2.follow(_ramp(duration=2.0, dq=1.0))
    prev = np.zeros(6)
    acc = []
    for k in range(200):
        if k == 100:
            ctl2.speed_target = 0.2
        st = ctl2.step()
        acc.append(np.max(np.abs(st.qd - prev)) / ctl2.dt)
        prev = st.qd
    assert ctl2.speed == pytest.approx(0.2)
    assert max(acc) < 1.05 * np.max(UR10E.acceleration_limits)
