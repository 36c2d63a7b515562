"""Demonstrations and data sets on a turned pack: parts, the other arm's waypoints and the
cameras follow the cell's pack pose (`Cell.T_world_pack`), not the tray read as world
coordinates."""

from pathlib import Path

import numpy as np
import pytest

from takeapart.demos import DemoGenerator, GeneratorConfig
from takeapart.perception.dataset_records import DatasetConfig
from takeapart.perception.scene_randomizer import SceneRandomizer
from takeapart.world.cell import Cell

TURNED = Path(__file__).parent / "fixtures" / "cells" / "pack_turned.yaml"


@pytest.fixture(scope="module")
def cell() -> Cell:
    return Cell.load(TURNED)


def _tray_inside(cell: Cell):
    tray = cell.spec.pack.tray
    half = np.array(tray.size[:2]) / 2 - tray.wall
    return np.array(tray.center[:2]) - half, np.array(tray.center[:2]) + half


def _local_xy(cell: Cell, p) -> np.ndarray:
    T = cell.T_world_pack
    return (np.asarray(p, float)[..., :2] - T[:2, 3]) @ T[:2, :2]


def _corners(T: np.ndarray, size) -> np.ndarray:
    hx, hy = 0.5 * np.asarray(size, float)[:2]
    c = np.array([[sx * hx, sy * hy, 0.0] for sx in (-1, 1) for sy in (-1, 1)])
    return c @ T[:3, :3].T + T[:3, 3]


def test_the_turn_matters(cell):
    """The tray read as world coordinates is a different place: the test below would catch it."""
    lo, hi = _tray_inside(cell)
    world_box_corner = np.array([hi[0], hi[1], 0.0])  # a corner of the tray as a world box
    local = _local_xy(cell, world_box_corner)
    assert np.any(local < lo) or np.any(local > hi)


def test_demo_parts_and_other_arm_stay_over_the_turned_tray(cell):
    lo, hi = _tray_inside(cell)
    yaw_pack = np.arctan2(cell.T_world_pack[1, 0], cell.T_world_pack[0, 0])
    with DemoGenerator(cell, "r1", GeneratorConfig(check_simulator=False)) as gen:
        rng = np.random.default_rng(3)
        for pc in gen.classes:
            for _ in range(40):
                T = gen._random_part_pose(pc, rng)
                local = _local_xy(cell, _corners(T, pc.size))
                assert np.all(local >= lo - 1e-9) and np.all(local <= hi + 1e-9), pc.label
                # the yaw is drawn within +-90 deg of the pack's axes
                d = np.arctan2(T[1, 0], T[0, 0]) - yaw_pack
                assert abs((d + np.pi) % (2 * np.pi) - np.pi) <= np.pi / 2 + 1e-9
        q = gen.other.observation
        found = 0
        for _ in range(20):
            q_next = gen._other_waypoint(q, gen.other.kinematics.fk(q)[:3, :3], rng)
            if q_next is None:
                continue
            found += 1
            p = gen.other.kinematics.fk(q_next)[:3, 3]
            local = _local_xy(cell, p)
            assert np.all(local >= lo - 1e-6) and np.all(local <= hi + 1e-6)
            q = q_next
        assert found > 0


def test_identity_pack_pose_draws_are_unchanged():
    """With the identity pack pose the draws are the tray's world box, bit for bit."""
    cell = Cell.load()
    with DemoGenerator(cell, "r1", GeneratorConfig(check_simulator=False)) as gen:
        xy = np.random.default_rng(0).uniform(gen._tray_lo, gen._tray_hi, (50, 2))
        assert all(np.array_equal(gen._pack_xy(p), p) for p in xy)


def test_data_set_scenes_jitter_inside_the_turned_tray_and_cameras_look_at_it(cell):
    lo, hi = _tray_inside(cell)
    cfg = DatasetConfig(count=2, seed=5, width=160, height=120)
    with SceneRandomizer(cfg, cell=cell) as scene:
        moved = 0
        for k in range(5):
            poses = scene._place(np.random.default_rng(k))
            for cid, T in poses.items():
                comp = cell.component(cid)
                local = _local_xy(cell, _corners(T, comp.size))
                assert np.all(local >= lo - 1e-9) and np.all(local <= hi + 1e-9), cid
                moved += not np.allclose(T, comp.T_world_part)
        # the parts are jittered (before, every draw fell outside the tray read as a world
        # box, and each part stayed where the file put it)
        assert moved >= 0.8 * 5 * len(poses)
        rng = np.random.default_rng(1)
        for robot in cell.robots:
            hits = []
            for _ in range(30):
                T, _q = scene._camera_pose(rng, robot)
                eye, z = T[:3, 3], T[:3, 2]
                hits.append(eye + z * (-eye[2] / z[2]))  # where the optical axis meets z = 0
            # look-at targets are jittered +-0.15 x +-0.1 m around the pack centre
            assert np.linalg.norm(np.mean(hits, axis=0)[:2] - cell.pack_center[:2]) < 0.06
