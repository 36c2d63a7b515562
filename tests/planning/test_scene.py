"""The planning scene: distances against analytic cases, replicas, grasps, and the fast
scene as a lower bound of the exact one."""

import coal
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.planning.scene import PlanningScene, capsule_transform
from takeapart.planning.segments import point_segment_distance, segment_segment_distance
from takeapart.planning.sphere_scene import SphereScene, box_cover_spheres, box_signed_distance
from takeapart.world.cell import Box, Cell
from takeapart.world.transforms import pose


@pytest.fixture(scope="module")
def cell():
    return Cell.load()


def _coal_distance(g1, t1, g2, t2):
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    return coal.distance(g1, t1, g2, t2, req, res)


def test_two_capsules_analytic():
    # parallel capsules 1 m long, axes 0.5 m apart, radii 0.1 and 0.05: gap 0.35 m
    a1, b1 = np.array([0.0, 0, 0]), np.array([1.0, 0, 0])
    a2, b2 = np.array([0.0, 0.5, 0]), np.array([1.0, 0.5, 0])
    d = _coal_distance(
        coal.Capsule(0.1, 1.0),
        capsule_transform(a1, b1),
        coal.Capsule(0.05, 1.0),
        capsule_transform(a2, b2),
    )
    assert d == pytest.approx(0.35, abs=1e-6)
    # crossed capsules, one 0.3 m above the other: gap 0.3 - 0.15
    a3, b3 = np.array([0.5, -1.0, 0.3]), np.array([0.5, 1.0, 0.3])
    d = _coal_distance(
        coal.Capsule(0.1, 1.0),
        capsule_transform(a1, b1),
        coal.Capsule(0.05, 2.0),
        capsule_transform(a3, b3),
    )
    assert d == pytest.approx(0.15, abs=1e-6)
    assert segment_segment_distance(a1, b1, a3, b3) - 0.15 == pytest.approx(0.15, abs=1e-12)


def test_capsule_and_box_analytic():
    # vertical capsule whose lower cap centre is 0.4 m above a box top: gap 0.4 - r
    box = coal.Box(0.5, 0.5, 0.2)
    tb = coal.Transform3s(np.eye(3), np.array([0.0, 0.0, -0.1]))
    a, b = np.array([0.1, 0.1, 0.4]), np.array([0.1, 0.1, 1.0])
    d = _coal_distance(coal.Capsule(0.07, 0.6), capsule_transform(a, b), box, tb)
    assert d == pytest.approx(0.33, abs=1e-6)
    # beside a box corner: distance from the segment's end to the corner minus r
    a, b = np.array([0.55, 0.45, 0.3]), np.array([0.55, 0.45, 0.9])
    corner = np.array([0.25, 0.25, 0.0])
    expect = np.linalg.norm(a - corner) - 0.05
    d = _coal_distance(coal.Capsule(0.05, 0.6), capsule_transform(a, b), box, tb)
    assert d == pytest.approx(expect, abs=1e-6)
    assert box_signed_distance(
        a, tb_matrix := pose((0, 0, -0.1)), [0.5, 0.5, 0.2]
    ) == pytest.approx(np.linalg.norm(a - corner), abs=1e-12)
    assert box_signed_distance(
        np.array([0.0, 0.0, -0.15]), tb_matrix, [0.5, 0.5, 0.2]
    ) == pytest.approx(-0.05)


@given(st.lists(st.floats(-1, 1), min_size=12, max_size=12))
@settings(max_examples=200, deadline=None)
def test_segment_distance_against_dense_sampling(xs):
    p1, q1, p2, q2 = (np.array(xs[i : i + 3]) for i in range(0, 12, 3))
    t = np.linspace(0, 1, 201)
    s1 = p1 + t[:, None] * (q1 - p1)
    s2 = p2 + t[:, None] * (q2 - p2)
    brute = np.linalg.norm(s1[:, None] - s2[None], axis=-1).min()
    d = segment_segment_distance(p1, q1, p2, q2)
    assert d <= brute + 1e-6  # segments shorter than 1e-6 m count as points
    assert d >= brute - 0.02 * (np.linalg.norm(q1 - p1) + np.linalg.norm(q2 - p2)) - 1e-9
    assert point_segment_distance(p1, p2, q2) <= np.linalg.norm(p1 - s2, axis=1).min() + 1e-12


def test_distance_below_the_tool_is_analytic(cell):
    scene = PlanningScene(cell, "r1")
    r1 = cell.robot("r1")
    T_tcp = pose((-0.3, 0.3, 0.6), (np.pi, 0.0, 0.0))  # tool pointing straight down
    q = r1.ik.solve_nearest(T_tcp, r1.home)
    # a box in mid-air whose top is 0.1 m below the TCP; the finger tips reach 2 mm past it
    scene.add_box(Box("probe", pose((-0.3, 0.3, 0.45)), np.array([0.2, 0.2, 0.1])))
    d = scene.distances(q)
    assert d.nearest_env.b == "probe"
    assert d.d_env == pytest.approx(0.098, abs=1e-6)
    assert d.nearest_env.point_b[2] == pytest.approx(0.5, abs=1e-6)


def test_replica_follows_the_other_robots_joint_state(cell, rng):
    scene = PlanningScene(cell, "r1")
    r1, r2 = cell.robot("r1"), cell.robot("r2")
    for _ in range(5):
        q1, q2 = rng.uniform(-np.pi, np.pi, 6), rng.uniform(-np.pi, np.pi, 6)
        scene.set_joint_state("r2", q2)
        d = scene.distances(q1).d_robot
        a1, b1, rr1 = r1.geometry.capsules_world(r1.kinematics.link_poses(q1))
        a2, b2, rr2 = r2.geometry.capsules_world(r2.kinematics.link_poses(q2))
        ref = (
            segment_segment_distance(a1[:, None], b1[:, None], a2[None], b2[None])
            - rr1[:, None]
            - rr2[None]
        ).min()
        if ref > 0:
            assert d == pytest.approx(ref, abs=1e-6)
        else:
            assert d <= 1e-9


def test_attached_part_collides_after_attach_and_not_after_detach(cell):
    scene = PlanningScene(cell, "r2")
    r2 = cell.robot("r2")
    T_tcp = pose((0.3, -0.3, 0.5), (np.pi, 0.0, 0.0))
    q = r2.ik.solve_nearest(T_tcp, r2.home)
    # an obstacle beside the suction cup, 3 cm higher than the cup's face: clear of the tool
    # (6 cm), but inside a module held flat against the cup
    scene.add_box(Box("obstacle", pose((0.39, -0.3, 0.45)), np.array([0.05, 0.05, 0.04])))
    before = scene.distances(q)
    assert before.d_env > 0.05
    scene.attach("leaf_cell_1", np.array([0.22, 0.30, 0.035]), pose((0.0, 0.0, 0.0175)))
    during = scene.distances(q)
    assert during.d_env < 0
    assert during.nearest_env.a == "r2/held:leaf_cell_1"
    scene.detach()
    assert scene.distances(q).d_env == pytest.approx(before.d_env, abs=1e-9)


def test_occupancy_octree_enters_d_env(cell):
    scene = PlanningScene(cell, "r1")
    r1 = cell.robot("r1")
    T_tcp = pose((-0.285, 0.285, 0.6), (np.pi, 0.0, 0.0))
    q = r1.ik.solve_nearest(T_tcp, r1.home)
    # a 5 x 5 patch of voxels (on the 0.03 m grid) centred under the TCP, its top face
    # 0.09 m below the TCP; the finger tips reach 2 mm below the TCP
    g = np.arange(-2, 3) * 0.03
    patch = np.array([[-0.285 + dx, 0.285 + dy, 0.495] for dx in g for dy in g])
    scene.set_occupancy(patch, 0.03)
    d = scene.distances(q)
    assert d.nearest_env.b == "octomap"
    assert d.d_env == pytest.approx(0.6 - 0.002 - 0.51, abs=1e-4)


def test_fast_scene_never_overestimates(cell, rng):
    exact = PlanningScene(cell, "r1")
    fast = SphereScene(cell, "r1")
    q2 = cell.robot("r2").observation
    exact.set_joint_state("r2", q2)
    fast.set_joint_state("r2", q2)
    size, T_tcp_part = np.array([0.3, 0.022, 0.022]), pose((0, 0, 0.011))
    for held in (False, True):
        if held:
            exact.attach("cable_1", size, T_tcp_part)
            fast.attach("cable_1", size, T_tcp_part)
        Q = rng.uniform(-np.pi, np.pi, (150, 6))
        B = fast.distances_batch(Q)
        for i, q in enumerate(Q):
            e = exact.distances(q)
            for key in ("d_env", "d_self", "d_robot"):
                ev, fv = getattr(e, key), getattr(B, key)[i]
                if ev > 0:
                    assert fv <= ev + 1e-9, (key, i)
                    assert fv >= ev - 0.03, (key, i)  # and not needlessly pessimistic
            if e.d_robot > 0 and not held:
                assert B.d_robot[i] == pytest.approx(e.d_robot, abs=1e-6)  # capsules: exact


def test_box_cover_spheres_contain_the_box(rng):
    size = np.array([0.3, 0.022, 0.05])
    c, r = box_cover_spheres(size)
    pts = rng.uniform(-0.5, 0.5, (5000, 3)) * size
    inside_any = (np.linalg.norm(pts[:, None] - c[None], axis=-1) <= r[None] + 1e-12).any(axis=1)
    assert inside_any.all()
