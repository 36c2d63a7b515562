"""plan_motion end to end: valid paths (re-checked densely in the exact scene), a Q with no
solution, clear reasons for bad goals, limits of the trajectory, determinism from the seed."""

import time

import numpy as np
import pytest

from takeapart.learning.region import RegionQ
from takeapart.planning.guidance import fallback_model
from takeapart.planning.planner import plan_motion
from takeapart.planning.queries import build_scenes, pick_goal, place_goal, start_configuration
from takeapart.planning.validity import FastValidity, exact_path_clearance
from takeapart.world.cell import Cell

DESIGN_KEYS = {
    "success", "reason", "planning_s", "simplify_s", "path_length_m", "joint_length_rad",
    "duration_s", "min_clearance_m",
}  # fmt: skip


@pytest.fixture(scope="module")
def cell():
    return Cell.load()


def _query(cell, robot, cid, stage, others=None):
    comp = cell.component(cid)
    scenes = build_scenes(cell, robot, others, target=comp, stage=stage)
    q_s = start_configuration(cell, robot, stage, comp, FastValidity(scenes.fast))
    T = pick_goal(comp) if stage == "pick" else place_goal(cell, comp)
    return scenes, q_s, T


def _plan(cell, robot, cid, stage, planner, seed, **kw):
    scenes, q_s, T = _query(cell, robot, cid, stage, kw.pop("others", None))
    kw.setdefault("model", fallback_model(cell, robot, stage))
    res = plan_motion(cell, scenes, robot, q_s, stage=stage, T_goal=T, planner=planner,
                      seed=seed, **kw)  # fmt: skip
    return res, scenes


def _assert_exactly_valid(res, scenes, cell):
    """The accepted path, densely re-checked against the EXACT planning scene (coal), and its
    time-parameterised samples in the fast scene."""
    v = FastValidity(scenes.fast)
    chk = exact_path_clearance(scenes.exact, res.path, v.R, step_m=0.01)
    # between two checked states the exact clearance can dip by at most step / 2
    assert chk.min_clearance_m - 0.005 > 0.0, chk
    assert chk.min_clearance_m >= res.problem.d_min - 0.5 * v.resolution_m, chk
    assert v.valid(res.trajectory.q).all()
    np.testing.assert_allclose(res.path[0], res.problem.q_start, atol=1e-9)
    np.testing.assert_allclose(res.path[-1], res.problem.q_goal, atol=1e-9)
    T = cell.robot(res.robot).kinematics.fk(res.path[-1])
    np.testing.assert_allclose(T[:3, 3], res.problem.T_world_goal[:3, 3], atol=1e-6)


@pytest.mark.parametrize(
    "robot,cid,stage,planner",
    [
        ("r1", "cable_1", "pick", "default"),
        ("r1", "cable_1", "pick", "gmm"),
        ("r1", "busbar_1", "place", "default"),
        ("r1", "busbar_1", "place", "gmm"),
        ("r2", "leaf_cell_3", "pick", "gmm"),
    ],
)
def test_paths_are_valid_in_the_exact_scene(cell, robot, cid, stage, planner):
    res, scenes = _plan(cell, robot, cid, stage, planner, seed=3)
    assert res.success, res.reason
    _assert_exactly_valid(res, scenes, cell)
    d = res.to_dict()
    assert DESIGN_KEYS <= set(d)
    assert d["path_length_m"] > 0 and d["duration_s"] > 0
    assert d["min_clearance_m"] >= res.problem.d_min - 0.005
    if planner == "gmm":
        assert d["in_q_raw"] is not None and d["simplification_left_q"] in (True, False)
        assert d["model_source"] == "given model"
    else:
        assert d["in_q_raw"] is None


def test_trajectory_within_limits_at_every_sample(cell):
    res, _ = _plan(cell, "r1", "service_plug_1", "place", "default", seed=5)
    assert res.success, res.reason
    tr = res.trajectory
    r = cell.robot("r1").params
    assert np.all(np.abs(tr.qd) <= r.velocity_limits * (1 + 1e-9))
    assert np.all(np.abs(tr.qdd) <= r.acceleration_limits * (1 + 1e-9))
    assert np.allclose(np.diff(tr.t)[:-1], 1.0 / tr.rate_hz)
    assert res.to_dict()["duration_s"] == pytest.approx(tr.duration_s)


def test_q_without_any_solution_still_solves(cell):
    """Q inside the table: every configuration whose TCP is in Q collides, so only the uniform
    share can solve; the efficient sampler finds Q empty of valid states and degrades."""
    r1 = cell.robot("r1")
    p_world = np.array([0.0, 0.3, -0.3])  # inside the table
    p_base = (np.linalg.inv(r1.T_world_base) @ np.append(p_world, 1.0))[:3]
    bad = RegionQ(np.ones(1), p_base[None], (0.05**2 * np.eye(3))[None], 7.8)
    for sampler in ("efficient", "rejection"):
        res, scenes = _plan(cell, "r1", "cable_1", "pick", "gmm", seed=1, sampler=sampler,
                            region=bad, model=None)  # fmt: skip
        assert res.success, res.reason
        _assert_exactly_valid(res, scenes, cell)
        st = res.stats["sampler"]
        assert st["accepted"] == 0 or sampler == "rejection"
        assert res.in_q_simplified == 0.0


def test_unreachable_goal_is_a_clear_reason_not_a_hang(cell):
    scenes, q_s, _ = _query(cell, "r1", "cable_1", "pick")
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [1.2, 0.0, 0.3]  # 2 m from r1's base
    t0 = time.perf_counter()
    res = plan_motion(cell, scenes, "r1", q_s, stage="pick", T_goal=T, planner="gmm", seed=0)
    assert time.perf_counter() - t0 < 2.0
    assert not res.success and res.reason.startswith("goal_unreachable")
    assert "no IK solution" in res.reason
    assert res.to_dict()["path_length_m"] is None


def test_goal_in_collision_is_a_clear_reason(cell):
    scenes, q_s, _ = _query(cell, "r1", "cable_1", "pick")
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [-0.1, 0.55, -0.05]  # the TCP 5 cm inside the table top, beside the tray
    res = plan_motion(cell, scenes, "r1", q_s, stage="pick", T_goal=T, planner="default", seed=0)
    assert not res.success and res.reason.startswith("goal_in_collision")
    assert "table" in res.reason  # the exact scene names the contact


def test_start_in_collision_is_a_clear_reason(cell):
    scenes, _, T = _query(cell, "r1", "cable_1", "pick")
    r1 = cell.robot("r1")
    q_bad = r1.ik.solve_nearest(np.array([[1, 0, 0, -0.1], [0, -1, 0, 0.55], [0, 0, -1, -0.05],
                                          [0, 0, 0, 1.0]]), r1.observation)  # fmt: skip
    res = plan_motion(cell, scenes, "r1", q_bad, stage="pick", T_goal=T, planner="gmm", seed=0)
    assert not res.success and res.reason.startswith("start_invalid")


def test_goal_rule_valid_and_nearest(cell):
    res, scenes = _plan(cell, "r2", "leaf_cell_2", "pick", "default", seed=2)
    assert res.success
    r2 = cell.robot("r2")
    v = FastValidity(scenes.fast)
    cand = r2.ik.solve_sorted(res.problem.T_world_goal, res.problem.q_start)
    ok = v.valid(cand)
    dist = np.linalg.norm(cand - res.problem.q_start, axis=1)
    assert np.isclose(np.linalg.norm(res.problem.q_goal - res.problem.q_start), dist[ok].min())


@pytest.mark.parametrize("planner", ["default", "gmm"])
def test_same_seed_same_path(cell, planner):
    a, _ = _plan(cell, "r1", "busbar_1", "place", planner, seed=11, exact_check=False)
    b, _ = _plan(cell, "r1", "busbar_1", "place", planner, seed=11, exact_check=False)
    assert a.success and b.success
    np.testing.assert_array_equal(a.raw_path, b.raw_path)
    np.testing.assert_array_equal(a.path, b.path)
    assert a.metrics.path_length_m == b.metrics.path_length_m


def test_goal_as_a_configuration(cell):
    scenes, q_s, T = _query(cell, "r2", "leaf_cell_2", "pick")
    q_g = cell.robot("r2").ik.solve_sorted(T, q_s)[0]
    res = plan_motion(cell, scenes, "r2", q_s, stage="pick", q_goal=q_g, planner="gmm", seed=4,
                      model=fallback_model(cell, "r2", "pick"), exact_check=False)  # fmt: skip
    assert res.success, res.reason
    np.testing.assert_allclose(res.path[-1], q_g)
    assert res.problem.goal is None  # no IK choice was made


@pytest.mark.parametrize("planner", ["default", "gmm"])
def test_other_seeds_other_raw_plans(cell, planner):
    """A trial's seed varies the planners' own random streams (issue 17): the raw RRTConnect
    paths of one query differ between seeds, while each ends at the same goal."""
    raw = []
    for seed in (11, 12, 13):
        res, _ = _plan(cell, "r1", "busbar_1", "place", planner, seed=seed, exact_check=False)
        assert res.success, res.reason
        np.testing.assert_allclose(res.raw_path[-1], res.problem.q_goal, atol=1e-9)
        raw.append(res.raw_path)
    differ = [
        a.shape != b.shape or not np.array_equal(a, b)
        for i, a in enumerate(raw) for b in raw[i + 1 :]
    ]  # fmt: skip
    assert all(differ), [r.shape for r in raw]
