"""The one goal-selection module (`planning.goals`) and the one TCP path-length function
(`robots.tcp.tcp_path_length`): analytic truth, and the same answers as the rules they
replace (kept here verbatim as references)."""

from __future__ import annotations

import numpy as np
import pytest

from takeapart.experiments import metrics as experiment_metrics
from takeapart.planning import goals
from takeapart.planning import metrics as planning_metrics
from takeapart.planning.metrics import path_metrics
from takeapart.planning.problem import ProblemError, select_goal
from takeapart.planning.queries import build_scenes, lifted, pick_goal, place_goal
from takeapart.planning.validity import FastValidity, joint_reach_bounds
from takeapart.robots.batch_fk import BatchFK
from takeapart.robots.tcp import tcp_path_length, tcp_positions
from takeapart.world.cell import Cell


@pytest.fixture(scope="module")
def cell() -> Cell:
    return Cell.load()


# -- path length ---------------------------------------------------------------------------


def _pan(r, theta: float, n: int) -> tuple[np.ndarray, float]:
    """n + 1 samples of a joint-1 pan through theta from the observation configuration and
    the TCP's radius about the (vertical) base axis."""
    q = np.array(r.observation, dtype=float)
    Q = q + np.outer(np.linspace(0.0, theta, n + 1), [1.0, 0, 0, 0, 0, 0])
    radius = float(np.linalg.norm((r.kinematics.fk(q)[:3, 3] - r.T_world_base[:3, 3])[:2]))
    return Q, radius


@pytest.mark.parametrize("robot", ["r1", "r2"])
@pytest.mark.parametrize("theta, n", [(0.5, 1), (0.5, 7), (1.3, 400), (-2.0, 50)])
def test_path_length_of_a_joint_1_pan_is_the_chord_sum(cell, robot, theta, n) -> None:
    # the TCP moves on a circle of radius r about the base axis: n equal chords of the arc
    # r * |theta| sum to n * 2 r sin(|theta| / 2n) exactly, which tends to r * |theta|
    r = cell.robot(robot)
    Q, radius = _pan(r, theta, n)
    chords = n * 2.0 * radius * np.sin(abs(theta) / (2 * n))
    assert tcp_path_length(r, Q) == pytest.approx(chords, rel=1e-9)
    if n >= 400:
        assert tcp_path_length(r, Q) == pytest.approx(radius * abs(theta), rel=1e-5)


def test_path_length_of_fewer_than_two_samples_is_zero(cell) -> None:
    r = cell.robot("r1")
    assert tcp_path_length(r, np.zeros((0, 6))) == 0.0
    assert tcp_path_length(r, r.observation[None]) == 0.0


def test_a_planned_path_is_measured_densified(cell) -> None:
    # two waypoints of a pan: the straight joint segment is densified before measuring, so
    # the length is the arc r * theta, not the chord between the ends
    r = cell.robot("r1")
    Q, radius = _pan(r, 1.0, 1)
    scenes = build_scenes(cell, "r1")
    R = joint_reach_bounds(scenes.fast)
    m = path_metrics(r, Q, R, 1.0)
    assert m.path_length_m == pytest.approx(radius * 1.0, rel=1e-4)
    assert m.path_length_m > 2 * radius * np.sin(0.5)


def test_every_path_length_is_the_one_function(cell) -> None:
    assert experiment_metrics.tcp_path_length is tcp_path_length
    assert planning_metrics.tcp_path_length is tcp_path_length
    assert experiment_metrics.tcp_positions is tcp_positions
    # the loop uses the same function (its former copy is gone)
    from takeapart import loop

    rng = np.random.default_rng(3)
    r = cell.robot("r2")
    Q = r.observation + np.cumsum(rng.normal(0.0, 0.02, (200, 6)), axis=0)
    assert loop.tcp_path_length is tcp_path_length
    assert tcp_path_length(r, Q[:1]) == 0.0
    # the TCP positions are those of the flange pose times the tool's flange-to-TCP pose
    L = BatchFK(r.params, r.T_world_base).link_poses(Q)[:, 7]
    np.testing.assert_array_equal(tcp_positions(r, Q), (L @ r.tool.T_flange_tcp)[:, :3, 3])


# -- goal selection ------------------------------------------------------------------------


def _goal_poses(cell) -> list[np.ndarray]:
    out = []
    for c in cell.components:
        out.append(pick_goal(c))
        out.append(lifted(pick_goal(c), 0.05))
        if c.label in cell.dropoffs:
            out.append(place_goal(cell, c))
    out.append(np.array([[1, 0, 0, 5.0], [0, -1, 0, 0], [0, 0, -1, 0.3], [0, 0, 0, 1]]))
    return out


def _reference_select_goal(robot, validity, T, q_start):
    """The planning problem's rule as it was before `goals` (problem.select_goal)."""
    cand = robot.ik.solve_sorted(np.asarray(T, dtype=float), q_start)
    if len(cand) == 0:
        return "goal_unreachable"
    d = validity.d_total(cand)
    ok = validity.within_limits(cand) & (d >= validity.d_min)
    if not ok.any():
        return "goal_in_collision"
    rank = int(np.flatnonzero(ok)[0])
    return cand[rank], len(cand), int(ok.sum()), rank


def _reference_loop_goal(robot, fast, T, q_ref, rng):
    """The loop's sampled rule as it is in loop.DisassemblyLoop._goal_q."""
    cand = robot.ik.solve_sorted(T, q_ref)
    ok = [q for q in cand if float(fast.distances_batch(q).d_total[0]) > 0.02]
    if not ok:
        return cand[0] if len(cand) else None
    return ok[int(rng.integers(len(ok)))]


@pytest.mark.parametrize("robot", ["r1", "r2"])
def test_nearest_valid_is_the_planning_problems_rule(cell, robot) -> None:
    r = cell.robot(robot)
    scenes = build_scenes(cell, robot)
    v = FastValidity(scenes.fast)
    q_s = r.observation
    seen = set()
    for T in _goal_poses(cell):
        ref = _reference_select_goal(r, v, T, q_s)
        try:
            got = select_goal(r, v, T, q_s)
        except ProblemError as exc:
            assert exc.reason == ref
            seen.add(exc.reason)
            continue
        q, n, n_ok, rank = ref
        np.testing.assert_array_equal(got.q_goal, q)
        assert (got.n_candidates, got.n_valid, got.branch_rank) == (n, n_ok, rank)
        assert got.distance_rad == pytest.approx(float(np.linalg.norm(q - q_s)), abs=0)
        b = goals.branches(r, v, T, q_s)
        assert goals.nearest_valid(b) == rank
        seen.add("ok")
    assert "ok" in seen and "goal_unreachable" in seen


@pytest.mark.parametrize("robot", ["r1", "r2"])
def test_sampled_goal_is_the_loops_rule_draw_for_draw(cell, robot) -> None:
    # same goals, and the generator left in the same state (the loop's later draws unchanged)
    r = cell.robot(robot)
    other = next(x for x in cell.robots if x.name != robot)
    rng_q = np.random.default_rng(11)
    for k in range(4):
        q_other = other.observation + rng_q.normal(0.0, 0.3, 6) * (k > 0)
        fast = build_scenes(cell, robot, {other.name: q_other}).fast
        check = goals.SceneCheck(fast)
        a, b = np.random.default_rng(k), np.random.default_rng(k)
        for T in _goal_poses(cell):
            for q_ref in (r.observation, r.home):
                ref = _reference_loop_goal(r, fast, T, q_ref, a)
                got = goals.goal_configuration("sampled", r, check, T, q_ref, b)
                if ref is None:
                    assert got is None
                else:
                    np.testing.assert_array_equal(got, ref)
        assert a.bit_generator.state == b.bit_generator.state


def test_the_loops_nearest_goal_is_the_nearest_valid_branch(cell) -> None:
    r = cell.robot("r1")
    check = goals.SceneCheck(build_scenes(cell, "r1").fast)
    for T in _goal_poses(cell):
        for q_ref in (r.observation, r.home):
            got = goals.goal_configuration("nearest", r, check, T, q_ref, None)
            cand = r.ik.solve_sorted(T, q_ref)  # nearest first
            assert (got is None) == (len(cand) == 0)
            if got is None:
                continue
            ok = [
                bool(check.within_limits(q)[0]) and check.d_total(q)[0] >= check.d_min for q in cand
            ]
            ref = cand[ok.index(True)] if any(ok) else cand[0]
            np.testing.assert_array_equal(got, ref)
    with pytest.raises(ValueError, match="goal policy"):
        goals.goal_configuration("random", r, check, T, r.observation, None)


def test_sampled_valid_draws_only_valid_branches_uniformly(cell) -> None:
    r = cell.robot("r2")
    fast = build_scenes(cell, "r2").fast
    check = goals.SceneCheck(fast)
    T = pick_goal(cell.components[0])
    b = goals.branches(r, check, T, r.observation)
    assert b.valid.sum() >= 2, "the test needs a pose with several valid branches"
    # the batched check is the per-branch check, bit for bit
    for q, d in zip(b.q, b.d_total, strict=True):
        assert float(fast.distances_batch(q).d_total[0]) == d
    rng = np.random.default_rng(0)
    counts = np.bincount([goals.sampled_valid(b, rng) for _ in range(4000)], minlength=len(b))
    assert np.all(counts[~b.valid] == 0)
    expected = 4000 / b.valid.sum()
    assert np.all(np.abs(counts[b.valid] - expected) < 5 * np.sqrt(expected))
    none = goals.Branches(b.q, b.d_total, np.zeros(len(b), dtype=bool))
    state = rng.bit_generator.state
    assert goals.sampled_valid(none, rng) is None
    assert rng.bit_generator.state == state  # nothing drawn
