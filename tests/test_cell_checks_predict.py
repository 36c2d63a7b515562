"""The self-checks that predict the run (issue 15): each new check passes on the built-in cell
and fails, naming the reason, on a hand-made cell that the run could not do."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from takeapart import cell_checks, loop, reach_checks
from takeapart.cell_checks import (
    check_cell,
    components_reachable_by_their_tool,
    dropoffs_hold_their_parts,
    dropoffs_reachable_by_their_tool,
)
from takeapart.config.schema import DEFAULT_CELL, parse_cell
from takeapart.perception.service import DetectionService
from takeapart.tasks.lookup import LookupTable
from takeapart.world.cell import Cell

BASE = yaml.safe_load(DEFAULT_CELL.read_text())
FIXTURES = Path(__file__).parent / "fixtures" / "cells"


def _cell(mutate) -> Cell:
    data = copy.deepcopy(BASE)
    mutate(data)
    return Cell(parse_cell(data, "test.yaml"), "test.yaml")


def _table(cell: Cell) -> LookupTable:
    return LookupTable.default(known_tools={r.tool.name for r in cell.robots})


def _by_name(checks) -> dict:
    return {c.name: c for c in checks}


@pytest.fixture(scope="module")
def service():
    return DetectionService()


@pytest.fixture(scope="module")
def default_checks(service):
    checks, _ = check_cell(Cell.load(), service=service)
    return _by_name(checks)


def test_the_checks_use_the_loops_approach_geometry():
    assert reach_checks.APPROACH_M == loop.APPROACH_M
    from takeapart import loop_motion

    assert reach_checks.FINGER_STANDOFF_M == loop_motion.FINGER_STANDOFF_M
    assert reach_checks.GRASP_CLEARANCE_M == loop.GRASP_CLEARANCE_M


def test_every_check_passes_on_the_default_cell(default_checks):
    for name in (
        "components_reachable_by_their_tool",
        "dropoffs_hold_their_parts",
        "dropoffs_reachable_by_their_tool",
        "detector_sees_every_component",
        "replica_distance_matches_simulator",
        # the checks that were there before stay
        "fk_matches_simulator",
        "components_reachable",
        "dropoffs_reachable",
        "observation_cameras_see_every_component",
        "fixed_depth_camera_sees_every_robot",
    ):
        assert default_checks[name].passed, (name, default_checks[name].detail)
    assert all(c.passed for c in default_checks.values())


def _r1_back_plug_far(d):
    """The issue's first failure: r1 0.2 m back and turned 30 deg; the service plug stays at
    x = 0.30, where only the vacuum robot reaches."""
    r1 = d["robots"][0]
    r1["base"] = {"xyz": [-1.05, 0.0, 0.0], "rpy": [0.0, 0.0, 0.5236]}
    r1.pop("observation")
    d["static"][1]["center"] = [-1.05, 0.0, -0.4]


def test_a_part_only_the_wrong_tool_reaches_fails_the_tool_check():
    cell = _cell(_r1_back_plug_far)
    table = _table(cell)
    check = components_reachable_by_their_tool(cell, table)
    assert not check.passed
    assert "service_plug_1 (three_finger_gripper)" in check.detail and "r1" in check.detail
    assert "leaf_cell" not in check.detail  # the vacuum robot still reaches the modules
    # the old check accepted any robot: it passes on the same cell, wrongly
    r2 = cell.robot("r2")
    plug = cell.component("service_plug_1")
    T = cell_checks.top_down_grasp(plug.T_world_part, plug.size)
    assert r2.ik.solve_nearest(T, r2.home) is not None


def test_a_grasp_in_collision_fails_the_tool_check():
    # the cable pressed against the tray's y- wall: the fingers close on it through the wall
    def m(d):
        d["pack"]["components"][4]["center"] = [0.02, -0.28, 0.02]

    cell = _cell(m)
    check = components_reachable_by_their_tool(cell, _table(cell))
    assert not check.passed
    assert check.detail == (
        "cable_1 (three_finger_gripper): r1 grasp: r1/tool_link touches tray_wall_y-"
    )


def _four_modules(d):
    d["pack"]["components"].insert(
        3,
        {"id": "leaf_cell_4", "label": "leaf_cell", "center": [0.26, -0.15, 0.0275],
         "size": [0.22, 0.30, 0.035]},
    )  # fmt: skip


def test_a_dropoff_too_small_for_four_modules_fails():
    plans, check = dropoffs_hold_their_parts(_cell(_four_modules))
    assert not check.passed
    assert "leaf_cell" in check.detail and "4 must go there" in check.detail
    assert "leaf_cell" not in plans


def test_a_class_with_parts_and_no_dropoff_fails():
    def m(d):
        d["dropoffs"] = [x for x in d["dropoffs"] if x["label"] != "cable"]

    _, check = dropoffs_hold_their_parts(_cell(m))
    assert not check.passed and "cable: 1 part(s), no drop-off" in check.detail


def test_a_dropoff_only_the_wrong_tool_reaches_fails():
    # the modules' area next to r1 (three fingers): the vacuum robot cannot reach its slots
    def m(d):
        d["dropoffs"][0] = {"label": "leaf_cell", "center": [-0.30, -0.575, 0.0],
                            "size": [0.80, 0.45]}  # fmt: skip

    cell = _cell(m)
    plans, held = dropoffs_hold_their_parts(cell)
    assert held.passed
    check = dropoffs_reachable_by_their_tool(cell, _table(cell), plans)
    assert not check.passed
    assert "leaf_cell slot" in check.detail
    assert "vacuum_gripper; r2 above the slot: no IK" in check.detail


def test_a_turned_dropoff_is_planned_turned():
    def m(d):
        d["dropoffs"][0] |= {"size": [0.45, 0.80], "yaw": np.pi / 2}

    cell = _cell(m)
    plans, held = dropoffs_hold_their_parts(cell)
    assert held.passed
    d = cell.dropoffs["leaf_cell"]
    for s in plans["leaf_cell"].slots:
        assert all(d.contains_xy(np.r_[c, 0.0], 1e-9) for c in s.corners())


def test_a_part_no_camera_sees_fails_the_detector_check(service):
    # the service plug set down on the table beyond both cameras' views
    def m(d):
        d["pack"]["components"][5]["center"] = [0.62, 0.7, 0.03]

    checks = _by_name(check_cell(_cell(m), service=service)[0])
    det = checks["detector_sees_every_component"]
    assert not det.passed and det.detail.endswith("service_plug_1")


def test_screws_switched_on_fail_the_detector_check(service):
    # issue 19: the shipped detector has AP 0 on screws; the segmentation check alone passed
    def m(d):
        for c in d["pack"]["components"]:
            c["enabled"] = True

    checks = _by_name(check_cell(_cell(m), service=service)[0])
    assert checks["observation_cameras_see_every_component"].passed
    det = checks["detector_sees_every_component"]
    assert not det.passed and "screw_1" in det.detail and "leaf_cell" not in det.detail


@pytest.fixture(scope="module")
def three(service):
    return Cell.load(FIXTURES / "three_robots.yaml")


def test_three_robots_check_replicas_pair_by_pair(three):
    from takeapart.world.sim import SimulatedCell

    with SimulatedCell(three) as sim:
        ok = cell_checks._replicas(three, sim)
        assert ok.passed and ok.detail.startswith("3 pair(s)")
        # a wrong simulator distance for the pair (r2, r3) only: the first pair alone hid it
        real = sim.min_distance_between_robots

        def skewed(a, b, **kw):
            d = real(a, b, **kw)
            return d + 0.05 if {a, b} == {"r2", "r3"} else d

        sim.min_distance_between_robots = skewed
        bad = cell_checks._replicas(three, sim)
    assert not bad.passed and bad.detail.startswith("r2-r3:")


@pytest.mark.parametrize("name", sorted(p.stem for p in FIXTURES.glob("*.yaml")))
def test_the_issue_fixture_cells_pass_every_check(name, service):
    cell = Cell.load(FIXTURES / f"{name}.yaml")
    checks = check_cell(cell, service=service)[0]
    failed = {c.name: c.detail for c in checks if not c.passed}
    assert not failed


def test_all_six_fixture_cells_are_there():
    names = {p.stem for p in FIXTURES.glob("*.yaml")}
    assert names == {
        "base_turned", "pack_turned", "four_modules", "five_modules", "three_robots",
        "all_at_once",
    }  # fmt: skip


def test_a_drop_off_place_too_near_a_base_fails_the_hold_check():
    """Five modules with the leaf cells' first area (0.34 x 1.36 m, centred 0.32 m in front of
    the vacuum robot's base): its middle place left 0.075 m to the base housing and the run's
    lift-off stopped there; the check now says so (one place of five dropped)."""

    data = yaml.safe_load((FIXTURES / "five_modules.yaml").read_text())
    leaf = next(d for d in data["dropoffs"] if d["label"] == "leaf_cell")
    base = next(r for r in data["robots"] if r["tool"] == "vacuum_gripper")["base"]["xyz"]
    leaf["center"] = [base[0] - 0.32, base[1], 0.0]
    leaf["size"] = [0.34, 1.36]
    cell = Cell(parse_cell(data, "<five modules, first area>"), "<five modules, first area>")
    _, check = cell_checks.dropoffs_hold_their_parts(cell)
    assert not check.passed
    assert "1 of them too near a robot's base" in check.detail and "5 must go there" in check.detail


def test_a_dropoff_beside_the_robots_own_base_fails_with_the_part_in_the_tool():
    # the measured random cell: the cable's area 0.27 m from the finger robot's base. Every
    # slot has IK, but the arm folds over it, and in the run the cable it carried met its own
    # upper arm (1146 contact cycles); the check now sees the part in the tool
    cell = Cell.load(FIXTURES.parent / "failing_cells" / "dropoff_beside_base.yaml")
    plans, held = dropoffs_hold_their_parts(cell)
    assert held.passed
    r2 = cell.robot("r2")
    slot = plans["cable"].slots[0]
    # IK alone says yes at both poses, at both set-down yaws
    for turn in (0.0, np.pi):
        poses = reach_checks._set_down_dict(r2, slot, 0.022, turn)
        assert reach_checks._reach(r2, None, poses) is None
    check = dropoffs_reachable_by_their_tool(cell, _table(cell), plans)
    assert not check.passed
    assert "cable slot 0 (three_finger_gripper; r2 set-down: r2/" in check.detail


def test_a_pick_reachable_only_on_another_ik_branch_fails_the_reach_check():
    """Random cell 1695008548: r1's leaf cells have a collision-free pre-grasp solution, but
    only on other branches than r1's observation pose's; the run (its plans keep the
    condition-number limit, so no plan leaves the branch) failed both, and the check passed
    them while it accepted any branch."""
    from takeapart.planning.condition_limit import branch_signs
    from takeapart.planning.scene import PlanningScene
    from takeapart.robots.singularity import SingularityMeasure

    cell = Cell.load(FIXTURES.parent / "failing_cells" / "pick_on_another_branch.yaml")
    check = cell_checks.components_reachable_by_their_tool(cell, _table(cell))
    assert not check.passed
    assert "leaf_cell_1 (vacuum_gripper): r1 pre-grasp" in check.detail
    # what the run could not use: a solution clear of collision on another branch
    r1 = cell.robot("r1")
    m = SingularityMeasure.of(r1)
    scene = PlanningScene(cell, "r1")
    for other in cell.robots:
        if other.name != "r1":
            scene.set_joint_state(other.name, other.observation)
    leaf = next(c for c in cell.components if c.id == "leaf_cell_1")
    _, T_pre = reach_checks.grasp_poses(r1, leaf.T_world_part, leaf.size)
    work = branch_signs(m, r1.observation)
    clear = [q for q in r1.ik.solve_sorted(T_pre, r1.observation)
             if scene.distances(q).d_total > 0.0]  # fmt: skip
    assert clear and all(branch_signs(m, q) != work for q in clear)
    assert not reach_checks.working_branch_solutions(r1, T_pre) or all(
        scene.distances(q).d_total <= 0.0 for q in reach_checks.working_branch_solutions(r1, T_pre)
    )


def test_a_part_and_its_slots_reached_only_by_different_robots_fails(monkeypatch):
    """Three robots, two with the vacuum gripper: where one reaches a module and only the
    other reaches the leaf cells' slots, no robot can take that module away; the check says
    so, naming both. The reach answers are set by hand (the rule, not the geometry)."""
    cell = Cell.load(FIXTURES / "three_robots.yaml")
    table = _table(cell)
    plans, held = dropoffs_hold_their_parts(cell)
    assert held.passed
    vac = [r.name for r in cell.robots if r.tool.name == "vacuum_gripper"]
    part_robot, slot_robot = vac
    leaf = next(c for c in cell.components if c.label == "leaf_cell")

    def slot_reach(cell_, robot, slot, height, scenes):
        return None if robot.tool.name != "vacuum_gripper" or robot.name == slot_robot else "far"

    def part_reach(robot, scene, poses, clear_m=0.0):
        return None if robot.name == part_robot else "far"

    monkeypatch.setattr(cell_checks, "slot_reachable", slot_reach)
    monkeypatch.setattr(cell_checks, "_reach", part_reach)
    check = dropoffs_reachable_by_their_tool(cell, table, plans)
    assert not check.passed
    assert (f"{leaf.id}: its part reached by {part_robot}, its drop-off's slots by "
            f"{slot_robot}, never by one robot") in check.detail  # fmt: skip
    # the robot that reaches the part reaching a slot too: every part has its robot
    monkeypatch.setattr(cell_checks, "slot_reachable", lambda c, r, s, h, sc: None)
    assert dropoffs_reachable_by_their_tool(cell, table, plans).passed
