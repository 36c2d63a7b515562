"""A pack at any pose (issue 15): parts and tray land where pack pose * local pose says, the
world and the planning scene turn the tray with it, and the observation pose follows it."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.config.schema import DEFAULT_CELL, parse_cell
from takeapart.errors import ConfigError
from takeapart.world.cell import Cell, auto_observation_pose

BASE = yaml.safe_load(DEFAULT_CELL.read_text())


def _cell(mutate=None) -> Cell:
    data = copy.deepcopy(BASE)
    if mutate is not None:
        mutate(data)
    return Cell(parse_cell(data, "test.yaml"), "test.yaml")


def _turned(xyz, yaw):
    def m(d):
        d["pack"]["pose"] = {"xyz": list(xyz), "yaw": yaw}

    return m


def _rz(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@settings(max_examples=15, deadline=None)
@given(
    x=st.floats(-0.3, 0.3),
    y=st.floats(-0.3, 0.3),
    yaw=st.floats(-np.pi, np.pi),
)
def test_components_and_tray_land_where_the_pack_pose_says(x, y, yaw):
    cell = _cell(_turned((x, y, 0.0), yaw))
    R, t = _rz(yaw), np.array([x, y, 0.0])
    for spec, comp in zip(BASE["pack"]["components"], cell.all_components, strict=True):
        want = R @ np.array(spec["center"]) + t
        np.testing.assert_allclose(comp.T_world_part[:3, 3], want, atol=1e-12)
        # the part's own yaw adds to the pack's: its x axis is the pack's turned by its yaw
        a = yaw + spec.get("yaw", 0.0)
        np.testing.assert_allclose(comp.T_world_part[:3, 0], [np.cos(a), np.sin(a), 0], atol=1e-12)
    tray = BASE["pack"]["tray"]
    boxes = {b.name: b for b in cell.static}
    sx, w = tray["size"][0], tray["wall"]
    wall = boxes["tray_wall_x+"]
    local = np.array([sx / 2 - w / 2, 0.0])
    np.testing.assert_allclose(wall.center[:2], (R[:2, :2] @ local) + t[:2], atol=1e-12)
    np.testing.assert_allclose(wall.T_world_box[:3, :3], R, atol=1e-12)
    np.testing.assert_allclose(cell.T_world_pack[:3, :3], R, atol=1e-12)
    np.testing.assert_allclose(cell.pack_center, t, atol=1e-12)


def test_identity_pose_leaves_the_default_cell_bit_for_bit():
    a, b = Cell.load(), _cell(_turned((0.0, 0.0, 0.0), 0.0))
    for ca, cb in zip(a.all_components, b.all_components, strict=True):
        assert np.array_equal(ca.T_world_part, cb.T_world_part)
    for ba, bb in zip(a.static, b.static, strict=True):
        assert np.array_equal(ba.T_world_box, bb.T_world_box)
    for ra, rb in zip(a.robots, b.robots, strict=True):
        assert np.array_equal(ra.observation, rb.observation)


def test_the_simulator_and_the_planning_scene_turn_the_tray():
    from takeapart.planning.scene import PlanningScene
    from takeapart.world.sim import SimulatedCell

    yaw = 0.7
    cell = _cell(_turned((0.1, -0.05, 0.0), yaw))
    with SimulatedCell(cell) as sim:
        for b in cell.static:
            if b.name.startswith("tray_"):
                np.testing.assert_allclose(sim.body_pose(b.name), b.T_world_box, atol=1e-6)
        comp = cell.components[0]
        np.testing.assert_allclose(sim.body_pose(comp.id), comp.T_world_part, atol=1e-6)
    scene = PlanningScene(cell, cell.robots[0].name)
    _, tf, _ = scene.static["tray_wall_x+"]
    np.testing.assert_allclose(tf.getRotation(), _rz(yaw), atol=1e-12)


def test_auto_observation_reproduces_the_default_cells_hand_written_poses():
    def drop_obs(d):
        for r in d["robots"]:
            r.pop("observation")

    explicit, auto = Cell.load(), _cell(drop_obs)
    for a, b in zip(explicit.robots, auto.robots, strict=True):
        np.testing.assert_allclose(b.observation_camera_pose, a.observation_camera_pose, atol=1e-12)
        np.testing.assert_allclose(b.observation, a.observation, atol=1e-9)
        T = auto_observation_pose(a.T_world_base, explicit.pack_center, 1.0, 0.22)
        np.testing.assert_allclose(T, a.observation_camera_pose, atol=1e-12)


def test_auto_observation_follows_a_turned_pack():
    def m(d):
        d["pack"]["pose"] = {"xyz": [0.1, 0.15, 0.0], "yaw": 1.0}
        for r in d["robots"]:
            r.pop("observation")

    cell = _cell(m)
    for r in cell.robots:
        T = r.observation_camera_pose
        d = r.T_world_base[:3, 3] - cell.pack_center
        d[2] = 0
        d /= np.linalg.norm(d)
        np.testing.assert_allclose(T[:3, 3], cell.pack_center + 0.22 * d + [0, 0, 1.0], atol=1e-9)
        # looking at the pack's centre
        ray = cell.pack_center - T[:3, 3]
        np.testing.assert_allclose(T[:3, 2], ray / np.linalg.norm(ray), atol=1e-9)
        # the camera really is there at the joint configuration
        np.testing.assert_allclose(
            r.kinematics.frame_pose(r.observation, "camera_link"), T, atol=1e-6
        )


def test_observation_in_the_pack_frame_turns_with_the_pack():
    obs = {"frame": "pack", "camera_position": [-0.22, 0.0, 1.0], "look_at": [0.0, 0.0, 0.0],
           "up": [0.0, 1.0, 0.0]}  # fmt: skip

    def m(d):
        d["robots"][0]["observation"] = obs
        d["pack"]["pose"] = {"xyz": [0.05, 0.1, 0.0], "yaw": 0.3}

    cell, ref = _cell(m), Cell.load()
    T = cell.robots[0].observation_camera_pose
    Tp = cell.T_world_pack
    np.testing.assert_allclose(T, Tp @ ref.robots[0].observation_camera_pose, atol=1e-12)


def test_dropoff_yaw_defaults_to_zero_and_turns_the_area():
    cell = Cell.load()
    assert all(d.yaw == 0.0 for d in cell.dropoffs.values())

    def m(d):
        d["dropoffs"][0]["yaw"] = np.pi / 2

    d = _cell(m).dropoffs["leaf_cell"]
    c = d.center
    # the area is 0.80 x 0.45: turned, a point 0.3 m off along world y lies inside, along x not
    assert d.contains_xy(c + [0.0, 0.3, 0.0]) and not d.contains_xy(c + [0.3, 0.0, 0.0])
    assert cell.dropoffs["leaf_cell"].contains_xy(c + [0.3, 0.0, 0.0])


@pytest.mark.parametrize(
    ("mutate", "field", "words"),
    [
        (lambda d: d["pack"].__setitem__("pose", {"xyz": [0, 0], "yaw": 0}), "pack.pose.xyz",
         "at least 3"),
        (lambda d: d["pack"].__setitem__("pose", {"yaw": "left"}), "pack.pose.yaw", "number"),
        (lambda d: d["pack"].__setitem__("pose", {"rpy": [0, 0, 1]}), "pack.pose.rpy",
         "unknown field"),
        (lambda d: d["dropoffs"][1].__setitem__("yaw", "x"), "dropoffs[1].yaw", "number"),
        (lambda d: d["dropoffs"][1].__setitem__("size", [0.2, 0.0]), "dropoffs[1].size", "> 0"),
        (lambda d: d["robots"][0]["observation"].__setitem__("frame", "base"),
         "robots[0].observation.frame", "pack"),
    ],
)  # fmt: skip
def test_bad_pack_pose_and_dropoff_fields_name_file_and_field(mutate, field, words):
    with pytest.raises(ConfigError) as ei:
        _cell(mutate)
    assert ei.value.source == "test.yaml"
    assert ei.value.field == field
    assert words in ei.value.problem


def test_no_computed_observation_in_reach_is_a_config_error():
    def m(d):
        d["robots"][0].pop("observation")
        d["pack"]["pose"] = {"xyz": [3.0, 0.0, 0.0], "yaw": 0.0}

    with pytest.raises(ConfigError) as ei:
        _cell(m)
    assert ei.value.field == "robots[0].observation"
    assert "give one" in ei.value.problem
