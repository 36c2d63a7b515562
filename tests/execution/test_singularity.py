"""Keeping the avoidance away from singularities (`execution.singularity`): a forced
avoidance episode (an obstacle comes at the tool from behind, and the avoidance flees along
the direction that stretches the arm into its elbow singularity), through the executor's
`_avoid` with the paper's mapping alone (it passes 1e6) and with ours (it keeps under the
barrier's level, and flees as far); the joint-space escape of an arm already past the limit;
give-up as the last resort."""

from types import SimpleNamespace

import numpy as np
import pytest

from takeapart.execution.executor import GiveUp, MotionRecord, ReactiveExecutor
from takeapart.execution.monitor import NEAR, Decision
from takeapart.execution.replanner import make_planner
from takeapart.robots.singularity import SingularityMeasure
from takeapart.sim.runtime import SimRuntime
from takeapart.world.cell import Cell

CYCLES = 500  # 4 s at 125 Hz


@pytest.fixture(scope="module")
def cell():
    return Cell.load()


def _executor(cell, q2: np.ndarray, **kw):
    sim = SimRuntime(cell)
    for r in cell.robots:
        sim.sim.set_joint_positions(r.name, r.observation)
    sim.sim.set_joint_positions("r2", q2)
    ex = ReactiveExecutor(cell, sim, make_planner(cell, "default", seed=1),
                          count_planning_time=False, **kw)  # fmt: skip
    rt = ex.robots["r2"]
    rt.motion = MotionRecord("r2", "forced avoidance", q2.copy(), 0.0)
    rt.state = "avoiding"
    return ex, sim, rt


def _push_direction(r, q: np.ndarray) -> np.ndarray:
    """A fixed tool direction, sideways around the base, along which a straight tool motion
    with the tool's orientation held drives this arm into the elbow singularity (q3 -> 0:
    the arm stretches out) within about 1.5 s at 0.2 m/s (the first test shows it)."""
    J = r.kinematics.jacobian(q)
    p = r.kinematics.fk(q)[:3, 3] - r.T_world_base[:3, 3]
    t = np.cross([0.0, 0.0, 1.0], p)
    t[2] = 0.0
    t /= np.linalg.norm(t)
    row = np.linalg.solve(J, np.eye(6))[4, :3]  # d q5 / d v
    return t * np.sign(row @ t) * -np.sign(q[4])


def _push(u: np.ndarray) -> Decision:
    # an obstacle right behind the tool: c points at it, and the tool (at rest, then moving
    # away from it) is driven along u
    return Decision(NEAR, 0.1, 1.0, vectors=-0.5 * u[None])


def _coming(u: np.ndarray) -> Decision:
    # a map obstacle behind the tool that comes at it: the avoidance flees along u
    pair = SimpleNamespace(b="octomap", kind="map")
    return Decision(NEAR, 0.1, 1.0, vectors=-0.5 * u[None], pairs=(pair,))


def _q_start(cell) -> np.ndarray:
    q = cell.robot("r2").observation.copy()
    q[4] = -0.35  # cond about 530
    return q


def _episode(cell, **kw) -> tuple[float, float, ReactiveExecutor]:
    """(peak condition number, the tool's travel along u, the executor) of a forced
    avoidance episode of CYCLES cycles: an obstacle comes at the tool from behind, closing
    faster than the arm moves, so the avoidance flees along u, towards the singularity."""
    r = cell.robot("r2")
    m = SingularityMeasure.of(r)
    ex, sim, rt = _executor(cell, _q_start(cell), **kw)
    ctl = rt.controller
    u = _push_direction(r, ctl.q)
    tcp0 = r.kinematics.fk(ctl.q)[:3, 3]
    peak = 0.0
    for _ in range(CYCLES):
        rt.prev_d = 0.11  # the gap closed 1 cm in one cycle: the obstacle comes at the arm
        ex._avoid(rt, _coming(u))
        ctl.step()
        peak = max(peak, float(m.condition_numbers(ctl.q)[0]))
    sim.close()
    return peak, float((r.kinematics.fk(ctl.q)[:3, 3] - tcp0) @ u), ex


def test_the_papers_mapping_alone_is_driven_past_the_limit(cell, monkeypatch):
    import takeapart.execution.reactions as reactions

    # the mapping as it was: a constant damping, no barrier, no escape
    monkeypatch.setattr(reactions, "sv_damping", lambda J: 0.05)
    monkeypatch.setattr(reactions, "keep_conditioned", lambda m, q, qd, c: (qd, 0.0))
    peak, travel, ex = _episode(cell, give_up=GiveUp(singular_condition=1e300))
    assert travel > 0.3  # it fled
    assert peak > 1e6  # far past GiveUp.singular_condition (1e4)


def test_the_avoidance_keeps_under_the_limit_along_a_forced_episode(cell):
    peak, travel, ex = _episode(cell)
    rt = ex.robots["r2"]
    assert rt.motion.status == "running", rt.motion.reason
    assert not any(e == "singular_escape" for _, _, e, _ in ex.log)  # never needed
    assert peak <= 0.5 * ex.give_up.singular_condition * 1.05  # the barrier's level
    assert travel > 0.3  # and it still fled as far as the paper's mapping


def test_an_arm_past_the_limit_escapes_in_joint_space_then_replans(cell):
    q = cell.robot("r2").observation.copy()
    q[4] = -0.02  # cond about 1.5e5
    m = SingularityMeasure.of(cell.robot("r2"))
    assert m.condition_numbers(q)[0] > 1e4
    ex, sim, rt = _executor(cell, q)
    ctl = rt.controller
    ex._avoid(rt, _push(_push_direction(cell.robot("r2"), q)))
    assert rt.state == "escaping" and rt.motion.escapes == 1
    assert any(e == "singular_escape" for _, _, e, _ in ex.log)
    while ctl.moving or not ctl.finished:
        ctl.step()
    sim.close()
    assert m.condition_numbers(ctl.q)[0] < 0.1 * ex.give_up.singular_condition
    assert np.max(np.abs(ctl.q - q)) < 0.6  # a short joint-space motion
    assert rt.motion.status == "running"


def test_give_up_stays_the_last_resort(cell):
    q = cell.robot("r2").observation.copy()
    q[4] = -0.02
    ex, sim, rt = _executor(cell, q, give_up=GiveUp(max_escapes=0))
    ex._avoid(rt, _push(_push_direction(cell.robot("r2"), q)))
    sim.close()
    assert rt.motion.status == "failed"
    assert "near-singular" in rt.motion.reason and "no escape" in rt.motion.reason
