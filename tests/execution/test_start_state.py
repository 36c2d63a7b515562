"""A start inside d_min freed by a short joint move (`execution.start_state`, MoveIt's
FixStartStateCollision): the function on an analytic clearance, and the executor on an arm
that stands 5 mm from a box it knows, with no path come by to back along."""

from __future__ import annotations

import numpy as np
import pytest

from takeapart.execution.executor import ReactiveExecutor
from takeapart.execution.replanner import make_planner
from takeapart.execution.start_state import free_start_nearby
from takeapart.planning.validity import DEFAULT_D_MIN
from takeapart.sim.runtime import SimRuntime
from takeapart.world.cell import Box, Cell
from takeapart.world.transforms import pose

LOWER, UPPER = -2 * np.pi * np.ones(6), 2 * np.pi * np.ones(6)


def _plane(Q):
    """The clearance of a wall at joint 0 = 0.3: it grows as joint 0 decreases."""
    return 0.3 - np.atleast_2d(Q)[:, 0]


def test_the_nearest_valid_sample_is_taken_and_it_is_valid():
    q = np.array([0.295, 0, 0, 0, 0, 0])  # 5 mm "from the wall", d_min 10 mm
    q_new = free_start_nearby(q, _plane, 0.01, LOWER, UPPER, np.random.default_rng(0))
    assert q_new is not None
    assert _plane(q_new)[0] >= 0.01
    assert np.all(np.abs(q_new - q) <= 0.02 * (UPPER - LOWER) + 1e-12)  # MoveIt's jiggle box
    # nearest of the valid samples drawn: the same draw, filtered by hand
    rng = np.random.default_rng(0)
    Q = q + rng.uniform(-0.02 * 4 * np.pi, 0.02 * 4 * np.pi, size=(100, 6))
    ok = Q[_plane(Q) >= 0.01]
    assert np.max(np.abs(q_new - q)) == pytest.approx(np.min(np.max(np.abs(ok - q), axis=1)))


def test_no_valid_state_within_the_jiggle_gives_none():
    q = np.array([0.5, 0, 0, 0, 0, 0])  # 0.2 rad into the wall: no sample gets out
    assert free_start_nearby(q, _plane, 0.01, LOWER, UPPER, np.random.default_rng(0)) is None


def test_a_state_behind_contact_is_not_taken():
    """A valid sample whose straight segment from the start crosses contact is refused."""

    def slab(Q):  # contact in the slab 0.30 < q0 < 0.32, clear on either side
        q0 = np.atleast_2d(Q)[:, 0]
        return np.minimum(np.abs(q0 - 0.31) - 0.01, 0.05)

    q = np.array([0.325, 0, 0, 0, 0, 0])  # 5 mm past the slab
    for seed in range(5):
        q_new = free_start_nearby(q, slab, 0.01, LOWER, UPPER, np.random.default_rng(seed))
        assert q_new is not None and q_new[0] > 0.32


def _boxed_in(cell, gap_fast=0.005):
    """r2 at its observation pose with a box under its tool, the fast scene's clearance
    `gap_fast` (inside d_min), and the goal a turn of the base away from it."""
    sim = SimRuntime(cell)
    for r in cell.robots:
        sim.sim.set_joint_positions(r.name, r.observation)
    ex = ReactiveExecutor(cell, sim, make_planner(cell, "default", seed=1),
                          count_planning_time=False)  # fmt: skip
    r2 = cell.robot("r2")
    tcp = r2.kinematics.fk(r2.observation)[:3, 3]
    size = np.array([0.1, 0.1, 0.1])
    rt = ex.robots["r2"]
    lo, hi = 0.0, 0.3  # the box's top below the tool: bisect to the clearance wanted
    for _ in range(40):
        g = 0.5 * (lo + hi)
        ex.set_known_objects([Box("under", pose(tcp - [0, 0, g + 0.05]), size)])
        d = float(rt.fast.distances_batch(r2.observation[None]).d_total[0])
        lo, hi = (g, hi) if d < gap_fast else (lo, g)
    assert 0.0 < d < DEFAULT_D_MIN
    return ex, sim


@pytest.mark.parametrize("free", [True, False])
def test_an_arm_standing_inside_d_min_moves_off_and_its_motion_is_done(free):
    cell = Cell.load()
    ex, sim = _boxed_in(cell)
    if not free:
        ex._free_start = lambda rt: False  # without the adapter: every plan fails
    r2 = cell.robot("r2")
    rec = ex.move("r2", r2.observation + np.array([0.6, 0, 0, 0, 0, 0]), "away")
    ex.run(max_time=20.0)
    sim.close()
    assert sim.real_contacts == []
    if free:
        assert rec.status == "done", (rec.reason, ex.log)
        assert [ev for _, r, ev, _ in ex.log if r == "r2"].count("free_start") == 1
        np.testing.assert_allclose(rec.q_path[-1], rec.q_goal, atol=1e-3)
    else:
        assert rec.status == "failed" and "start_invalid" in rec.reason, rec.reason
