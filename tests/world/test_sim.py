"""The simulated cell: joint states, grasps, rendering and real contacts."""

import numpy as np
import pytest

from takeapart.perception.camera import project_points
from takeapart.world.cell import Cell
from takeapart.world.sim import SimulatedCell
from takeapart.world.transforms import inverse, pose


@pytest.fixture(scope="module")
def cell():
    return Cell.load()


@pytest.fixture
def sim(cell):
    s = SimulatedCell(cell)
    yield s
    s.close()


def test_joint_state_and_link_pose_agree_with_kinematics(cell, sim, rng):
    r = cell.robot("r2")
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 6)
        sim.set_joint_positions("r2", q)
        np.testing.assert_allclose(sim.joint_positions("r2"), q)
        np.testing.assert_allclose(sim.link_pose("r2", "tcp"), r.kinematics.fk(q), atol=1e-6)


def test_attached_part_moves_with_the_tool_and_stays_after_detach(cell, sim):
    r = cell.robot("r2")
    part = "leaf_cell_2"
    T0 = sim.body_pose(part)
    grasp = pose(T0[:3, 3] + [0, 0, 0.0175], (np.pi, 0.0, 0.0))
    q = r.ik.solve_nearest(grasp, r.home)
    sim.set_joint_positions("r2", q)
    sim.attach(part, "r2")
    T_tcp_part = inverse(sim.link_pose("r2", "tcp")) @ sim.body_pose(part)
    lifted = r.ik.solve_nearest(pose(grasp[:3, 3] + [0.1, -0.2, 0.3], (np.pi, 0.0, 0.3)), q)
    sim.set_joint_positions("r2", lifted)
    np.testing.assert_allclose(
        sim.body_pose(part), sim.link_pose("r2", "tcp") @ T_tcp_part, atol=1e-6
    )
    assert np.linalg.norm(sim.body_pose(part)[:3, 3] - T0[:3, 3]) > 0.3
    sim.detach(part)
    held_at = sim.body_pose(part)
    sim.set_joint_positions("r2", r.home)
    np.testing.assert_allclose(sim.body_pose(part), held_at, atol=1e-9)


def test_render_labels_and_depth_match_geometry(cell, sim):
    r = cell.robot("r1")
    sim.set_joint_positions("r1", r.observation)
    frame = sim.render_robot_camera("r1")
    T_wc = frame.T_world_camera
    for cid in ("leaf_cell_1", "service_plug_1"):
        comp = cell.component(cid)
        top = comp.T_world_part[:3, 3] + [0, 0, comp.size[2] / 2]
        p_cam = (inverse(T_wc) @ np.append(top, 1.0))[:3]
        uv = project_points(p_cam[None], frame.intrinsics)[0][0]
        u, v = int(round(uv[0])), int(round(uv[1]))
        assert frame.labels[frame.segmentation[v, u]] == cid
        assert frame.depth[v, u] == pytest.approx(p_cam[2], abs=5e-3)


def test_contacts_and_collisions(cell, sim):
    assert sim.collisions() == []
    r = cell.robot("r1")
    # drive the TCP 5 cm into the table top, beside the tray
    q = r.ik.solve_nearest(pose((-0.5, 0.55, -0.05), (np.pi, 0.0, 0.0)), r.home)
    sim.set_joint_positions("r1", q)
    hits = sim.collisions()
    assert any(c.b == "table" or c.a == "table" for c in hits)
    assert all(c.distance <= 0 for c in hits)


def test_obstacle_can_be_added_and_moved(cell, sim):
    from takeapart.world.cell import Box

    sim.add_obstacle(Box("ball", pose((0.0, 0.0, 1.5)), np.array([0.1, 0.1, 0.1])))
    assert not any("ball" in (c.a, c.b) for c in sim.collisions())
    tcp = sim.link_pose("r1", "tcp")
    sim.set_body_pose("ball", pose(tcp[:3, 3]))
    assert any("ball" in (c.a, c.b) for c in sim.collisions())
    with pytest.raises(ValueError):
        sim.add_obstacle(Box("ball", pose((0, 0, 2.0)), np.array([0.1, 0.1, 0.1])))


def test_support_share_is_the_face_a_surface_bears(cell, sim):
    """A module held over the tray's floor falls flat (the floor bears all of it); held over
    the 2 cm wall, the wall's top bears a strip across its 0.3 m side (the rays every
    centimetre: 2 rows of 31), where a real module would tip over."""
    part = "leaf_cell_1"
    T = sim.body_pose(part)
    T[2, 3] += 0.2
    sim.set_body_pose(part, T)
    bottom, top, bodies = sim.support_under(part)
    assert bodies == {"tray_floor"} and sim.support_share(part) == pytest.approx(1.0)
    wall = sim.body_pose("tray_wall_y-")
    over = T.copy()
    over[:2, 3] = wall[:2, 3]
    sim.set_body_pose(part, over)
    _, top, bodies = sim.support_under(part)
    assert bodies == {"tray_wall_y-"}
    assert top == pytest.approx(wall[2, 3] + 0.045, abs=0.01)  # the wall's top
    assert sim.support_share(part) == pytest.approx(2 / 31)
