"""The expert-demonstration generator: checked, smooth, reproducible demonstrations; the
shipped case-study-III models; the `takeapart demos` command."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from takeapart.commands import demos as demos_cmd
from takeapart.demos import (
    DemoGenerator,
    GeneratorConfig,
    min_jerk_via,
    motion_needs,
    reach_bounds,
)
from takeapart.errors import UserError
from takeapart.grasping import top_down_grasp
from takeapart.learning.demos import load_demonstrations
from takeapart.learning.frames import task_frames
from takeapart.learning.gmr import reference_path
from takeapart.learning.store import packaged_store
from takeapart.planning.scene import PlanningScene
from takeapart.world.cell import Cell
from takeapart.world.transforms import inverse

CASES = [("r1", "pick", 2), ("r1", "place", 2), ("r2", "pick", 1), ("r2", "place", 1)]


@pytest.fixture(scope="module")
def cell() -> Cell:
    return Cell.load()


@pytest.fixture(scope="module")
def generated(cell):
    """(robot, stage) -> GenerationResult, a few demonstrations each."""
    out = {}
    for i, (robot, stage, n) in enumerate(CASES):
        with DemoGenerator(cell, robot) as gen:
            out[(robot, stage)] = gen.generate_many(stage, n, np.random.default_rng(40 + i))
    return out


def _records(generated):
    return [r for res in generated.values() for r in res.records]


def test_min_jerk_via_passes_the_via_point_at_rest_ends() -> None:
    p0, via, p1 = np.zeros(3), np.array([0.3, 0.2, 0.4]), np.array([0.6, -0.1, 0.0])
    tau = np.linspace(0, 1, 2001)
    x = min_jerk_via(p0, via, p1, 0.4, tau)
    np.testing.assert_allclose(x[0], p0, atol=1e-12)
    np.testing.assert_allclose(x[-1], p1, atol=1e-12)
    np.testing.assert_allclose(min_jerk_via(p0, via, p1, 0.4, np.array([0.4]))[0], via,
                               atol=1e-12)
    v = np.gradient(x, tau, axis=0)
    assert np.abs(v[0]).max() < 1e-2 and np.abs(v[-1]).max() < 1e-2


def test_motion_bound_holds_for_random_segments(cell) -> None:
    """The bound L_i |dq_i| is never exceeded by any capsule end point of the arm."""
    robot = cell.robot("r1")
    L = reach_bounds(robot)
    rng = np.random.default_rng(3)
    for _ in range(50):
        q0 = rng.uniform(-np.pi, np.pi, 6)
        q1 = q0 + rng.normal(0, 0.05, 6)
        lam = np.linspace(0, 1, 21)
        pts = []
        for s in lam:
            a, b, _ = robot.geometry.capsules_world(robot.kinematics.link_poses(q0 + s * (q1 - q0)))
            pts.append(np.concatenate([a, b]))
        pts = np.stack(pts)
        moved = np.linalg.norm(pts - pts[0], axis=2).max()
        assert moved <= motion_needs(q1 - q0, L)[0] + 1e-9


def test_every_demonstration_is_collision_free_and_within_limits(cell, generated) -> None:
    cfg = GeneratorConfig()
    for rec in _records(generated):
        d = rec.demo
        robot = cell.robot(d.robot)
        scene = PlanningScene(cell, d.robot)
        if rec.T_tcp_part is not None:
            scene.attach("part", rec.part_size, rec.T_tcp_part)
        assert all(robot.kinematics.within_limits(q) for q in rec.q)
        assert all(cell.robot(rec.other).kinematics.within_limits(q) for q in rec.q_other)
        # the recorded poses are the FK of the recorded joint states, in the base frame
        T_bw = inverse(robot.T_world_base)
        for k in (0, d.n_samples // 2, d.n_samples - 1):
            np.testing.assert_allclose(d.T_base_ee[k], T_bw @ robot.kinematics.fk(rec.q[k]),
                                       atol=1e-9)
        p_goal = d.positions[-1]
        p_start = d.positions[0]
        # samples: the margins; between samples: the midpoint of every step, no contact
        for k in range(d.n_samples):
            scene.set_joint_state(rec.other, rec.q_other[k])
            s = scene.distances(rec.q[k])
            assert s.d_robot >= cfg.margin_m and s.d_self >= cfg.margin_m, (d.name, k, s)
            near = min(np.linalg.norm(d.positions[k] - p_goal),
                       np.linalg.norm(d.positions[k] - p_start)) <= cfg.approach_zone_m
            assert s.d_env >= (cfg.contact_margin_m if near else cfg.margin_m), (d.name, k, s)
            if k + 1 < d.n_samples:
                scene.set_joint_state(rec.other, 0.5 * (rec.q_other[k] + rec.q_other[k + 1]))
                assert scene.distances(0.5 * (rec.q[k] + rec.q[k + 1])).d_total > 0, (d.name, k)


def test_demonstrations_start_and_end_on_their_frames(cell, generated) -> None:
    for (robot, stage), res in generated.items():
        for rec in res.records:
            d = rec.demo
            assert (d.robot, d.stage) == (robot, stage)
            np.testing.assert_allclose(d.positions[0], d.T_base_start[:3, 3], atol=1e-12)
            np.testing.assert_allclose(d.positions[-1], d.T_base_goal[:3, 3], atol=1e-12)
            # the frames follow the one convention (translation only, obstacle = other TCP)
            r = cell.robot(robot)
            T_bw = inverse(r.T_world_base)
            p_obst = (T_bw @ cell.robot(rec.other).kinematics.fk(rec.q_other[0]))[:3, 3]
            np.testing.assert_allclose(d.frames, task_frames(d.T_base_ee[0], d.T_base_ee[-1],
                                                             p_obst), atol=1e-12)
            T_goal_world = r.T_world_base @ d.T_base_ee[-1]
            if stage == "pick":  # the goal is the top-down grasp of the part
                G = top_down_grasp(rec.T_world_part, rec.part_size)
                np.testing.assert_allclose(T_goal_world[:3, 3], G[:3, 3], atol=1e-6)
                assert T_goal_world[2, 2] < -0.999  # tool pointing down
            else:  # the part ends above its class's drop-off area
                area = cell.dropoffs[rec.part_label]
                part = T_goal_world @ rec.T_tcp_part
                assert np.all(np.abs(part[:2, 3] - area.center[:2]) <= area.size / 2 + 0.03)
                bottom = part[2, 3] - rec.part_size[2] / 2
                assert 0.02 <= bottom - area.center[2] <= 0.06


def test_demonstrations_are_smooth(cell, generated) -> None:
    for rec in _records(generated):
        d = rec.demo
        dt = np.diff(d.t)
        assert np.all(dt <= 1.0 / 30.0 + 1e-9)
        v = np.diff(d.positions, axis=0) / dt[:, None]
        a = np.diff(v, axis=0) / dt[1:, None]
        assert np.linalg.norm(v, axis=1).max() < 1.2  # m/s
        assert np.linalg.norm(a, axis=1).max() < 6.0  # m/s^2
        assert np.linalg.norm(v[0]) < 0.05 and np.linalg.norm(v[-1]) < 0.05  # rest at ends
        qd = np.abs(np.diff(rec.q, axis=0)) / dt[:, None]
        assert np.all(qd <= cell.robot(d.robot).params.velocity_limits)
        assert 1.5 < d.duration_s < 8.0


def test_same_seed_same_demonstrations(cell, generated) -> None:
    """A fresh generator with the fixture's seed draws the same first demonstration, bit for
    bit (the fixture drew its r1 picks from default_rng(40))."""
    with DemoGenerator(cell, "r1") as gen:
        again = gen.generate_many("pick", 1, np.random.default_rng(40))
    a, b = generated[("r1", "pick")].records[0], again.records[0]
    assert a.attempts == b.attempts
    assert np.array_equal(a.demo.t, b.demo.t)
    assert np.array_equal(a.demo.T_base_ee, b.demo.T_base_ee)
    assert np.array_equal(a.demo.frames, b.demo.frames)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.q_other, b.q_other)


def test_shipped_models_reproduce_a_new_pick(cell) -> None:
    store = packaged_store()
    for key in ("ur10e.three_finger_gripper", "ur10e.vacuum_gripper"):
        for stage in ("pick", "place"):
            m = store.get(key, stage)
            assert m.components >= 2 and m.training is not None
            assert m.training.n_demos >= 30
    # r1 picks the built-in cable from its observation pose, r2 resting at its own
    r1, r2 = cell.robot("r1"), cell.robot("r2")
    T_bw = inverse(r1.T_world_base)
    cable = cell.component("cable_1")
    T_start = T_bw @ r1.kinematics.fk(r1.observation)
    T_goal = T_bw @ top_down_grasp(cable.T_world_part, cable.size)
    p_obst = (T_bw @ r2.kinematics.fk(r2.observation))[:3, 3]
    gmm = store.get(f"ur10e.{r1.tool_name}", "pick").reproduce(task_frames(T_start, T_goal, p_obst))
    path = reference_path(gmm, n_points=60)
    assert np.linalg.norm(path.positions[-1] - T_goal[:3, 3]) < 0.04
    assert np.linalg.norm(path.positions[0] - T_start[:3, 3]) < 0.06
    assert path.positions[:, 2].max() > T_goal[2, 3] + 0.1  # lifted on the way


def _app() -> typer.Typer:
    a = typer.Typer(pretty_exceptions_enable=False)
    demos_cmd.register(a)

    @a.callback()
    def _root() -> None:  # keep `demos` a sub-command
        pass

    return a


def test_demos_command_round_trip(tmp_path: Path) -> None:
    out = tmp_path / "d" / "r2.pick.npz"
    res = CliRunner().invoke(_app(), ["demos", "--robot", "r2", "--stage", "pick", "--count",
                                      "1", "--seed", "5", "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert {"count", "robot", "stage", "rejected", "mean_duration_s", "mean_path_length_m",
            "path"} <= set(doc)
    assert (doc["count"], doc["robot"], doc["stage"]) == (1, "r2", "pick")
    back = load_demonstrations(out)
    assert len(back) == 1 and back[0].robot == "r2" and back[0].stage == "pick"
    assert abs(back[0].duration_s - doc["mean_duration_s"]) < 1e-9
    assert not list(out.parent.glob(".*.tmp"))  # written atomically, nothing left over


@pytest.mark.parametrize(
    ("args", "what"),
    [
        (["--robot", "r9", "--stage", "pick"], "--robot"),
        (["--robot", "r1", "--stage", "carry"], "--stage"),
        (["--robot", "r1", "--stage", "pick", "--count", "0"], "--count"),
        (["--robot", "r1", "--stage", "pick", "--out", "demos.txt"], "suffix"),
    ],
)
def test_demos_command_bad_input(tmp_path: Path, args: list[str], what: str) -> None:
    if "--out" not in args:
        args = [*args, "--out", str(tmp_path / "x.npz")]
    else:
        args = [a if a != "demos.txt" else str(tmp_path / a) for a in args]
    res = CliRunner().invoke(_app(), ["demos", *args])
    assert isinstance(res.exception, UserError), res.output
    assert what in str(res.exception)
    assert not (tmp_path / "x.npz").exists()


def test_demonstrations_carry_the_joint_configurations_they_were_made_of(cell, generated):
    """A demonstration's joint configurations are the expert's: their forward kinematics is
    its recorded TCP path (a round trip), and the arm keeps one branch all the way (the
    learned goal branch reads the last one)."""
    from takeapart.planning.learned_goal import branches_of
    from takeapart.robots.singularity import SingularityMeasure
    from takeapart.robots.tcp import tcp_positions

    for (robot, _stage), res in generated.items():
        r = cell.robot(robot)
        for rec in res.records:
            d = rec.demo
            assert d.q is not None and d.q.shape == (d.n_samples, 6)
            np.testing.assert_array_equal(d.q, rec.q)
            np.testing.assert_allclose(tcp_positions(r, d.q, world=False), d.positions,
                                       atol=1e-9)  # fmt: skip
            assert len(set(branches_of(SingularityMeasure.of(r), d.q[::5]))) == 1
