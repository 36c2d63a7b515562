"""The held part's pose re-fitted from the map voxels its slip left unfiltered."""

from __future__ import annotations

import numpy as np
import pytest

from takeapart.execution.held_refit import refit_held_pose

SIZE = np.array([0.30, 0.22, 0.035])
VOXEL = 0.03
PADDING = 0.04  # the map's self filter around a held part
SLACK = VOXEL * np.sqrt(3) / 2


def _pose(x, y, yaw, z=-0.0175):
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = [x, y, z]
    return T


def _surface(T, size, step=0.005):
    h = size / 2
    g = [np.arange(-h[i], h[i] + 1e-9, step) for i in range(3)]
    pts = np.array(np.meshgrid(*g, indexing="ij")).reshape(3, -1).T
    on = np.any(np.abs(np.abs(pts) - h) < step / 2, axis=1)
    return pts[on] @ T[:3, :3].T + T[:3, 3]


def _unfiltered_voxels(T_true, T_believed):
    """Voxel centres of the true part's surface that the filter (believed box + padding)
    leaves in the map."""
    pts = _surface(T_true, SIZE)
    keys = np.unique(np.floor(pts / VOXEL).astype(int), axis=0)
    centres = (keys + 0.5) * VOXEL
    local = (centres - T_believed[:3, 3]) @ T_believed[:3, :3]
    kept = ~np.all(np.abs(local) <= SIZE / 2 + PADDING, axis=1)
    return centres[kept]


@pytest.mark.parametrize(
    "dx,dy,yaw_deg", [(0.03, 0.0, 0.0), (0.02, -0.015, 6.0), (-0.025, 0.02, -9.0)]
)
def test_a_slipped_part_is_found_near_where_it_is_and_covers_what_the_map_sees(dx, dy, yaw_deg):
    believed = _pose(0.0, 0.0, 0.0)
    true = _pose(dx, dy, np.radians(yaw_deg))
    vox = _unfiltered_voxels(true, believed)
    assert len(vox) > 0  # the slip is visible in the map
    T = refit_held_pose(vox, SIZE, believed, SLACK)
    assert T is not None
    # every unfiltered voxel is inside the re-fitted box plus the filter's padding now
    local = (vox - T[:3, 3]) @ T[:3, :3]
    assert np.all(np.abs(local) <= SIZE / 2 + PADDING)
    # and the re-fit is near the truth: its corners within one voxel of the true corners
    corners = np.array([[sx, sy, 0.0] for sx in (-1, 1) for sy in (-1, 1)]) * SIZE / 2
    got = corners @ T[:3, :3].T + T[:3, 3]
    want = corners @ true[:3, :3].T + true[:3, 3]
    assert np.max(np.linalg.norm(got - want, axis=1)) < VOXEL


def test_no_voxels_or_something_else_gives_none():
    believed = _pose(0.0, 0.0, 0.0)
    assert refit_held_pose(np.zeros((0, 3)), SIZE, believed, SLACK) is None
    far = np.array([[0.5, 0.0, 0.0]])  # an obstacle half a metre away: no slip explains it
    assert refit_held_pose(far, SIZE, believed, SLACK) is None


def _executor_holding_a_slipped_module(shift, yaw):
    """r2 (the cell's last robot) holds a leaf cell 0.25 m above where it lay, the map built
    with the part where the loop believes it; then the part slips in the tool and two frames
    come. The test's side reads the world's truth (it is the judge); the executor does not."""
    from takeapart.execution.executor import ReactiveExecutor
    from takeapart.execution.replanner import make_planner
    from takeapart.grasping import GRASP_CLEARANCE_M
    from takeapart.runtime.interfaces import JointCommand
    from takeapart.sim.runtime import SimRuntime
    from takeapart.world.cell import Cell
    from takeapart.world.transforms import pose

    cell = Cell.load()
    rt = SimRuntime(cell)
    for r in cell.robots:
        rt.sim.set_joint_positions(r.name, r.observation)
    robot = cell.robots[-1]
    leaf = next(c for c in cell.components if c.label == "leaf_cell")
    T_part = rt.sim.body_pose(leaf.id)
    top = T_part[:3, 3] + [0, 0, leaf.size[2] / 2]
    q = robot.ik.solve_nearest(pose(top, (np.pi, 0.0, 0.0)), robot.home)
    rt.robots[robot.name].write(JointCommand(q))
    rt.step()
    ex = ReactiveExecutor(cell, rt, make_planner(cell, "default", seed=1),
                          count_planning_time=False)  # fmt: skip
    T_tcp = robot.kinematics.fk(q)
    T_held = T_part.copy()
    T_held[2, 3] += GRASP_CLEARANCE_M
    assert ex.grasp(robot.name, leaf.id, np.asarray(leaf.size), np.linalg.inv(T_tcp) @ T_held)
    up = robot.ik.solve_nearest(pose(top + [0, 0, 0.25], (np.pi, 0.0, 0.0)), q)
    rt.robots[robot.name].write(JointCommand(up))
    rt.step()
    ex.step()
    ex.scan()
    assert rt.grippers[robot.name].slip(np.asarray(shift), yaw) == leaf.id
    ex.scan()
    ex.step()
    ex.scan()
    return ex, rt, robot, leaf


@pytest.mark.parametrize("forget", [True, False])
def test_the_refitted_part_leaves_none_of_its_voxels_in_the_map(forget):
    """After a slip the voxels beside the believed box are the part (the evidence the refit
    uses). Once the pose in the tool is corrected, the map must hold none of the part: its
    surface voxels became model cells, whose rays stop short of them, and those under it no
    ray reaches, so without freeing what the corrected box explains they stay (the slip
    trial's `held:leaf_cell_1 - octomap at 0.009 m`, 59 failed starts)."""
    ex, rt, robot, leaf = _executor_holding_a_slipped_module((0.03, 0.01), np.radians(10.0))
    try:
        if not forget:
            ex.wmap.forget = lambda points: 0
        T_true = rt.sim.body_pose(leaf.id)

        def part_voxels():
            occ = ex.wmap.occupied_centers()
            local = (occ - T_true[:3, 3]) @ T_true[:3, :3]
            return occ[np.all(np.abs(local) <= np.asarray(leaf.size) / 2 + 0.02, axis=1)]

        assert part_voxels().shape[0] > 0  # what the believed box no longer filters
        assert ex._refit_held(robot.name)
        for _ in range(3):
            ex.step()
            ex.scan()
        left = part_voxels()
        if forget:
            assert left.shape[0] == 0, left
            arm = ex.robots[robot.name]
            near = arm.exact.pairs_within(arm.controller.q, 0.01, include_static=True)
            assert not [p for p in near if "/held:" in p.a], near  # a start the planner takes
        else:
            assert left.shape[0] > 0  # the regression this guards against
    finally:
        rt.close()
