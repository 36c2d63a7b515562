"""The loop's fast paths give the same answers as the full work they skip.

A recorded multi-second run (both arms on crossing paths, a crate drifting through the
cell, then a still phase) runs with every fast path on. At every fixed-camera frame it is
checked against the baseline computed beside it: a full render and a full integration
(every frame, every voxel against every self-filter body) into a map of its own. At every
cycle the pruned contact judge is checked against the every-pair judge, also on a run forced
into contact (an arm driven into the table and a box thrown through an arm).
"""

from __future__ import annotations

import numpy as np
import pytest

from takeapart.execution.executor import ReactiveExecutor
from takeapart.execution.replanner import make_planner
from takeapart.perception.workspace import WorkspaceMap
from takeapart.planning.queries import pick_goal
from takeapart.runtime.interfaces import JointCommand
from takeapart.sim.judge import ContactJudge
from takeapart.sim.runtime import SimRuntime
from takeapart.world.cell import Box, Cell
from takeapart.world.obstacles import ScriptedObstacle
from takeapart.world.transforms import pose


@pytest.fixture(scope="module")
def cell():
    return Cell.load()


class CheckedCamera:
    """The fast camera, and beside it the baseline: a full render integrated in full."""

    def __init__(self, ex: ReactiveExecutor, fast_cam, cell):
        self.ex, self.fast, self.name, self.rate_hz = ex, fast_cam, fast_cam.name, fast_cam.rate_hz
        self.ref = WorkspaceMap(cell, prune_filter=False, reuse_rays=False)
        self.frames = 0
        self.worst_depth = 0.0

    def capture(self):
        frame = self.fast.capture()
        full = self.fast._sim.render_fixed_camera(self.name, shadow=False)
        self.worst_depth = max(self.worst_depth, float(np.abs(frame.depth - full.depth).max()))
        self.ref.integrate(
            full.depth,
            full.intrinsics,
            full.T_world_camera,
            self.ex._joint_states(),
            self.ex.held_parts(),
        )
        self.frames += 1
        return frame


def _keys(m: WorkspaceMap) -> set[tuple[int, int, int]]:
    return {tuple(k) for k in m.map.occupied_keys().tolist()}


def test_fast_camera_map_and_judge_match_the_baseline_on_a_moving_obstacle_run(cell):
    rt = SimRuntime(cell)  # every fast path on
    for r in cell.robots:
        rt.sim.set_joint_positions(r.name, r.observation)
    ex = ReactiveExecutor(
        cell, rt, make_planner(cell, "default", seed=3), count_planning_time=False
    )
    assert ex.wmap.map.prune_filter and ex.wmap.map.reuse_rays and ex.skip_same_frame
    checked = CheckedCamera(ex, ex.camera, cell)
    ex.camera = checked
    known = [c.as_box() for c in cell.components][:3]  # the rest stay in the map
    checked.ref.set_known_objects(known)
    ex.set_known_objects(known)
    crate = Box("crate", pose((0.0, 0.7, 0.7)), np.array([0.12, 0.12, 0.12]), (0.9, 0.2, 0.1, 1))
    path = np.array([[0.0, 0.75, 0.75], [0.0, 0.2, 0.55], [0.2, -0.1, 0.5]])
    rt.add_obstacle(ScriptedObstacle(crate, np.array([0.0, 2.0, 3.5]), path))
    ex.scan()
    every = ContactJudge(rt.sim, prune=False)
    pruned = ContactJudge(rt.sim, prune=True)
    sep_full = np.inf
    mismatched_maps: list[float] = []
    contacts_full = 0

    def check(ex):
        nonlocal sep_full, contacts_full
        if _keys(ex.wmap) != _keys(checked.ref):
            mismatched_maps.append(ex.t)
        a = [(c.a, c.b, c.distance) for c in every.collisions(0.02)]
        b = [(c.a, c.b, c.distance) for c in pruned.collisions(0.02)]
        assert a == b, ex.t
        # and with a wider margin, where near pairs are judged in every run of this scene
        wide = [(c.a, c.b, c.distance) for c in every.collisions(0.1)]
        assert wide == [(c.a, c.b, c.distance) for c in pruned.collisions(0.1)], ex.t
        contacts_full += len(wide)
        sep_full = min(sep_full, rt.sim.min_distance_between_robots("r1", "r2", 1.0))

    ex.step_hooks.append(check)
    for robot, cid in (("r1", "service_plug_1"), ("r2", "leaf_cell_1")):
        r = cell.robot(robot)
        ex.move(robot, r.ik.solve_nearest(pick_goal(cell.component(cid)), r.observation), cid)
    ex.run(until=lambda: ex.t > 3.6, max_time=10.0)  # the crate stops at 3.5 s
    for name in ex.robots:  # then everything comes to rest
        ex.abort(name, "the test's still phase")
    ex.run(until=lambda: not any(a.controller.moving for a in ex.robots.values()), max_time=5.0)
    # one camera period at rest: the last frame may have been rendered while an arm was
    # still braking, so the first frame after rest renders once more
    for _ in range(int(np.ceil(ex.runtime.rate_hz / ex.camera.rate_hz)) + 1):
        ex.step()
    renders = checked.fast.renders
    for _ in range(125):  # a second with nothing moving: frames reused, integration skipped
        ex.step()
    assert checked.fast.renders == renders
    rt.close()
    assert checked.frames >= 40
    assert checked.worst_depth <= 1e-3
    assert mismatched_maps == []
    assert len(_keys(checked.ref)) > 0
    # the fast paths did skip work (else this test proves nothing about them)
    assert checked.fast.renders < checked.frames
    assert ex.times.integrated < ex.times.frames
    assert pruned.queries < every.queries / 3
    # the runtime's pruned separation equals the every-pair running minimum
    assert rt.min_separation == sep_full
    assert contacts_full > 0  # a 10 cm margin: the near pairs were judged, not just skipped


def test_pruned_judge_finds_every_contact_on_a_run_forced_into_contact(cell):
    rt = SimRuntime(cell, fast=None)
    sim = rt.sim
    every = ContactJudge(sim, prune=False)
    pruned = ContactJudge(sim, prune=True)
    r1 = cell.robot("r1")
    q_in = r1.ik.solve_nearest(pose((-0.5, 0.55, -0.05), (np.pi, 0.0, 0.0)), r1.home)
    found = 0
    # r1 from its observation pose 5 cm into the table; a box thrown through r2's arm
    tcp2 = cell.robot("r2").kinematics.fk(cell.robot("r2").observation)[:3, 3]
    box = Box("thrown", pose(tcp2 + [0.0, 0.6, 0.0]), np.array([0.1, 0.1, 0.1]))
    rt.add_obstacle(
        ScriptedObstacle(
            box, np.array([0.0, 1.0]), np.array([tcp2 + [0, 0.6, 0], tcp2 - [0, 0.6, 0]])
        )
    )
    for r in cell.robots:
        sim.set_joint_positions(r.name, r.observation)
    for s in np.linspace(0.0, 1.0, 125):
        rt.robots["r1"].write(JointCommand((1 - s) * r1.observation + s * q_in))
        rt.step()
        for margin in (0.0, 0.01):
            a = [(c.a, c.b, c.distance, c.point_a) for c in every.collisions(margin)]
            b = [(c.a, c.b, c.distance, c.point_a) for c in pruned.collisions(margin)]
            assert a == b
            found += len(a)
        d_full = sim.min_distance_between_robots("r1", "r2", 1.0)
        every.separation = min(every.separation, d_full)
        d = pruned.robot_distance_below("r1", "r2", pruned.separation)
        if d is not None:
            pruned.separation = min(pruned.separation, d)
        assert pruned.separation == every.separation
    table = [c for c in rt.real_contacts if "table" in (c[1], c[2])]
    thrown = [c for c in rt.real_contacts if "thrown" in (c[1], c[2])]
    rt.close()
    assert found > 0 and table and thrown  # it did touch: the table and the thrown box


def test_reused_no_return_rays_give_the_same_map(cell):
    """Frames whose no-return pixels are the last frame's reuse its clear rays: the same map
    as computing them again."""
    rt = SimRuntime(cell)
    try:
        sim = rt.sim
        js = {r.name: r.observation for r in cell.robots}
        for name, q in js.items():
            sim.set_joint_positions(name, q)
        fast = WorkspaceMap(cell, reuse_rays=True)
        full = WorkspaceMap(cell, prune_filter=False, reuse_rays=False)
        masks = []
        T = sim.body_pose("leaf_cell_1")
        for step in range(3):
            if step == 1:  # a part slides on the pack: returns change, not the sky
                T[:3, 3] += [0.03, 0.02, 0.0]
                sim.set_body_pose("leaf_cell_1", T)
            if step == 2:  # the arm swings up: the sky changes too
                js = {**js, "r2": js["r2"] + np.array([0.8, -0.6, 0.0, 0.0, 0.0, 0.0])}
                sim.set_joint_positions("r2", js["r2"])
            f = sim.render_fixed_camera(shadow=False)
            masks.append(f.depth == 0)
            for m in (fast, full):
                m.integrate(f.depth, f.intrinsics, f.T_world_camera, js)
            assert _keys(fast) == _keys(full)
        same = [np.array_equal(masks[i], masks[i + 1]) for i in range(2)]
        assert same == [True, False]
        assert fast.map.rays_reused == 1
    finally:
        rt.close()
