"""The loop's drop-off slots (loop_slots.DropoffSlots) and its cell-model match
(loop_model): pure bookkeeping, checked against hand-computed cases and invariants."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.loop_model import match_components, never_detected
from takeapart.loop_slots import SIZE_TOLERANCE_M, DropoffSlots, plan_areas
from takeapart.tasks.placement import AreaFull
from takeapart.world.cell import Cell

LEAF = np.array([0.22, 0.30, 0.035])
_CELL: list[Cell] = []


def _cell() -> Cell:
    if not _CELL:
        _CELL.append(Cell.load())
    return _CELL[0]


def _nothing(pts: np.ndarray) -> np.ndarray:
    return np.zeros(len(pts), bool)


def _overlap(a, b) -> bool:
    """Two slots' footprints (axis-aligned here: yaw 0 or pi/2) overlap or touch within 1 mm."""
    def box(s):
        fp = s.footprint if abs(np.sin(s.yaw)) < 0.5 else s.footprint[::-1]
        return s.center[:2] - fp / 2, s.center[:2] + fp / 2

    (alo, ahi), (blo, bhi) = box(a), box(b)
    return bool(np.all(alo < bhi + 1e-3) and np.all(blo < ahi + 1e-3))


def test_the_default_leaf_area_holds_three_and_a_fourth_is_full():
    cell = _cell()
    slots = DropoffSlots(cell, _nothing)
    slots.plan("leaf_cell", [LEAF] * 3, 3)
    assert "leaf_cell" not in slots.full
    got = [slots.take("leaf_cell", f"t{i}", LEAF) for i in range(3)]
    assert len({s.index for s in got}) == 3
    assert not any(_overlap(a, b) for i, a in enumerate(got) for b in got[i + 1 :])
    with pytest.raises(AreaFull, match="holds"):
        slots.take("leaf_cell", "t3", LEAF)
    full = DropoffSlots(cell, _nothing)
    full.plan("leaf_cell", [LEAF] * 4, 4)
    assert "holds 3 parts" in full.full["leaf_cell"]
    with pytest.raises(AreaFull):
        full.take("leaf_cell", "t0", LEAF)


def test_a_slot_given_back_is_taken_again_and_occupied_places_are_skipped():
    cell = _cell()
    d = cell.dropoffs["leaf_cell"]
    slots = DropoffSlots(cell, _nothing)
    slots.plan("leaf_cell", [LEAF], 3)
    a = slots.take("leaf_cell", "a", LEAF)
    slots.give_back("leaf_cell", "a")
    assert slots.take("leaf_cell", "b", LEAF).index == a.index
    # something stands on the area's x- third: no slot there
    busy = DropoffSlots(cell, lambda p: p[:, 0] < d.center[0] - d.size[0] / 6)
    busy.plan("leaf_cell", [LEAF], 2)
    for k in range(2):
        s = busy.take("leaf_cell", f"t{k}", LEAF)
        assert s.center[0] - 0.11 > d.center[0] - d.size[0] / 6 - 1e-9


@settings(max_examples=40, deadline=None)
@given(
    grow=st.lists(st.floats(0.0, 0.04), min_size=2, max_size=3),
    base=st.floats(0.08, 0.2),
)
def test_larger_parts_later_replan_the_free_places_never_over_a_taken_one(grow, base):
    """Parts measured larger than the slots replan the free places; the taken slots stay,
    and no two slots handed out overlap (or AreaFull says why)."""
    cell = _cell()
    slots = DropoffSlots(cell, _nothing)
    first = np.array([base, base * 0.7, 0.03])
    slots.plan("leaf_cell", [first], 1 + len(grow))
    got = [slots.take("leaf_cell", "t0", first)]
    for k, g in enumerate(grow):
        size = first + [g, g, 0.0]
        try:
            s = slots.take("leaf_cell", f"t{k + 1}", size)
        except AreaFull:
            continue
        assert np.all(s.footprint + SIZE_TOLERANCE_M + 1e-9 >= np.sort(size[:2])[::-1])
        got.append(s)
    for i, a in enumerate(got):
        for b in got[i + 1 :]:
            assert not _overlap(a, b), (a, b)


def test_book_objects_match_the_model_one_to_one_within_the_gate():
    cell = _cell()
    comps = cell.components
    pos = {c.id: c.T_world_part[:3, 3] for c in comps}
    objs = {
        "leaf_cell_1": ("leaf_cell", pos["leaf_cell_2"] + [0.03, 0.0, 0.0]),  # named otherwise
        "leaf_cell_2": ("leaf_cell", pos["leaf_cell_1"]),
        "leaf_cell_9": ("leaf_cell", pos["leaf_cell_1"] + [0.01, 0.0, 0.0]),  # a duplicate
        "busbar_1": ("busbar", pos["busbar_1"] + [0.2, 0.0, 0.0]),  # beyond the gate
        "cable_1": ("busbar", pos["cable_1"]),  # the wrong class
    }
    m = match_components(comps, objs)
    assert m == {"leaf_cell_1": "leaf_cell_2", "leaf_cell_2": "leaf_cell_1"}
    assert never_detected(comps, m) == ["leaf_cell_3", "busbar_1", "cable_1", "service_plug_1"]


def test_more_detections_than_the_model_has_do_not_fill_the_area():
    """Four leaf-cell objects in the book (one a false detection) and three in the model: the
    area for three is planned, and the fourth part fails alone, when it comes; four in the
    model as well: the area is full from the start, for every part of the class."""
    from types import SimpleNamespace

    from takeapart.tasks.lookup import LookupTable

    cell = _cell()
    table = LookupTable.default(known_tools={r.tool.name for r in cell.robots})
    objs = [SimpleNamespace(id=f"leaf_cell_{i}", label="leaf_cell") for i in range(1, 5)]
    book = SimpleNamespace(objects=objs, table=table)  # what plan_areas reads of a book
    extents = {f"leaf_cell_{i}": LEAF for i in range(1, 5)}
    slots = DropoffSlots(cell, _nothing)
    full = plan_areas(slots, book, extents)
    assert "leaf_cell" not in full and len(slots.free("leaf_cell")) == 3
    for i in range(3):
        slots.take("leaf_cell", f"leaf_cell_{i + 1}", LEAF)
    with pytest.raises(AreaFull):
        slots.take("leaf_cell", "leaf_cell_4", LEAF)
    # the model with four as well (a hand-made cell): full before anything moves
    comps = [c for c in cell.components if c.label == "leaf_cell"]
    four = comps + [dataclasses.replace(comps[0], id="leaf_cell_4")]
    slots4 = DropoffSlots(SimpleNamespace(dropoffs=cell.dropoffs, components=four), _nothing)
    full4 = plan_areas(slots4, book, extents)
    assert "holds 3 parts" in full4["leaf_cell"][0]
    assert full4["leaf_cell"][1] == [f"leaf_cell_{i}" for i in range(1, 5)]


def test_a_larger_part_replans_for_the_parts_still_to_come_not_every_free_place():
    """One cable planned (four places of its measured width fit); measured twice as wide
    when it is taken, it needs one place, which the area has: no AreaFull."""
    cell = _cell()
    slots = DropoffSlots(cell, _nothing)
    slots.plan("cable", [np.array([0.30, 0.022, 0.022])], 1)
    assert len(slots.free("cable")) >= 3
    s = slots.take("cable", "cable_1", np.array([0.30, 0.06, 0.022]))
    assert s.footprint[1] >= 0.06 - 1e-9


def test_a_place_in_front_of_a_base_is_not_usable_and_one_further_off_is():
    """`clear_of_bases`: the five-module case (a module's near edge 0.17 m in front of a base,
    0.075 m from its housing) is refused, the same place 0.30 m off is kept, and so is one
    beside the base's axis far enough along y."""
    from pathlib import Path

    from takeapart.loop_slots import BASE_CLEAR_M, base_spheres, clear_of_bases
    from takeapart.tasks.placement import Slot

    cell = Cell.load(Path(__file__).parents[1] / "fixtures" / "cells" / "five_modules.yaml")
    r = cell.robots[-1]
    b = r.T_world_base[:3, 3]
    inward = -np.sign(b[0])  # from the base towards the table's middle
    usable = clear_of_bases(cell, 0.035)
    fp = np.array([0.30, 0.22])

    def at(edge: float, dy: float = 0.0) -> Slot:
        return Slot(0, np.array([b[0] + inward * (edge + fp[0] / 2), b[1] + dy, 0.0]), 0.0, fp)

    assert not usable(at(0.17))
    assert usable(at(0.30))
    assert usable(at(0.17, dy=0.45))
    # the base and shoulder spheres: none of them moves with the joints past the first
    c, rad = base_spheres(r, turns=4)
    assert len(c) % 4 == 0 and np.all(rad > 0)
    assert np.all(np.linalg.norm(c[:, :2] - b[:2], axis=1) < 0.3)
    assert BASE_CLEAR_M > 0.05 + 0.01  # more than the monitor's map margin and contact margin


def test_a_robot_takes_the_first_free_slot_it_reaches_and_the_first_where_it_reaches_none():
    cell = _cell()
    slots = DropoffSlots(cell, _nothing)
    slots.plan("leaf_cell", [LEAF] * 3, 3)
    first, second, _ = slots.free("leaf_cell")
    got = slots.take("leaf_cell", "a", LEAF, lambda s: s.index != first.index)
    assert got.index == second.index  # the first free one it reaches
    assert slots.take("leaf_cell", "b", LEAF, lambda s: False).index == first.index
    assert [s.index for s in slots.free("leaf_cell")] == [2]


def test_slot_reach_answers_by_ik_on_the_working_branch():
    """Every default leaf slot is reachable by the vacuum robot (the default job sets parts
    down there); a slot moved 3 m off is not, and answers are cached per slot."""
    from takeapart.loop_slots import SlotReach

    cell = _cell()
    slots = DropoffSlots(cell, _nothing)
    slots.plan("leaf_cell", [LEAF] * 3, 3)
    vac = next(r.name for r in cell.robots if r.tool.name == "vacuum_gripper")
    reach = SlotReach(cell)
    assert all(reach(vac, s, LEAF[2]) for s in slots.free("leaf_cell"))
    far = dataclasses.replace(slots.free("leaf_cell")[0], center=np.array([3.0, 0.0, 0.0]))
    assert not reach(vac, far, LEAF[2])
    assert len(reach._cache) == 4


def test_a_slot_under_a_part_still_to_take_is_not_given_to_another_part():
    from takeapart.loop_slots import lies_on
    from takeapart.tasks.placement import Slot
    from takeapart.tasks.state import TrackedObject
    from takeapart.world.transforms import pose

    slot = Slot(1, np.array([0.29, -0.575, 0.0]), 0.0, np.array([0.30, 0.22]))
    part = TrackedObject("leaf_cell_2", "leaf_cell", 2, "vacuum_gripper",
                         pose((0.254, -0.543, 0.02)))  # fmt: skip
    ext = {"leaf_cell_2": np.array([0.30, 0.22, 0.035])}
    assert lies_on(slot, [part], ext)
    assert not lies_on(slot, [], ext)
    beside = TrackedObject("leaf_cell_2", "leaf_cell", 2, "vacuum_gripper",
                           pose((0.29 + 0.15 + 0.16, -0.575, 0.02)))  # fmt: skip
    assert not lies_on(slot, [beside], ext)  # 1 cm beyond the slot's side


def test_the_tool_reach_past_a_part_worked_by_hand():
    """Three-finger tool: fingers b and c at (+-0.03, -0.03) m from the axis with 22 mm radius
    reach 0.0424 + 0.022 = 0.0644 m; their lowest point is 2 mm under the TCP, which stands
    12 mm above the top face: 10 mm above it, under the 1 cm margin + 2 cm tolerance, so they
    count; the body (lowest 4 cm over the TCP: 52 mm above the face) does not. Past a 16 mm
    screw: 0.0644 - 0.008. The vacuum cup (25 mm, on the face) reaches past no module."""
    from takeapart.planning.sphere_scene import (
        MONITOR_CONTACT_MARGIN_M,
        SET_DOWN_TOLERANCE_M,
        cover_bulge_m,
        set_down_gap_m,
        tool_reach_past_m,
    )
    from takeapart.robots.tools import THREE_FINGER_GRIPPER, VACUUM_GRIPPER

    screw = np.array([0.016, 0.016, 0.008])
    fingers = np.hypot(0.03, 0.03) + 0.022
    assert tool_reach_past_m(THREE_FINGER_GRIPPER, screw) == pytest.approx(fingers - 0.008)
    assert tool_reach_past_m(THREE_FINGER_GRIPPER, [0.14, 0.03, 0.008]) == pytest.approx(
        fingers - 0.015)  # the busbar: its short side decides
    assert tool_reach_past_m(VACUUM_GRIPPER, LEAF) == 0.0
    margins = MONITOR_CONTACT_MARGIN_M + SET_DOWN_TOLERANCE_M
    assert set_down_gap_m([screw], THREE_FINGER_GRIPPER) == pytest.approx(
        fingers - 0.008 + margins)
    assert set_down_gap_m([screw]) == pytest.approx(cover_bulge_m(screw) + margins)
    assert set_down_gap_m([LEAF], VACUUM_GRIPPER) == set_down_gap_m([LEAF])


def test_parts_set_down_by_fingers_are_spaced_for_the_fingers_where_an_area_holds_several():
    """The full pack's six screws in its 0.30 m area: every two slots at least the fingers'
    gap apart (edge to edge); an area for one part keeps the set-down's gap without the tool
    (the built-in cell's single busbar, cable and plug areas are planned as before)."""
    from takeapart.config.schema import DEFAULT_CELL
    from takeapart.planning.sphere_scene import set_down_gap_m
    from takeapart.robots.tools import THREE_FINGER_GRIPPER
    from takeapart.tasks.lookup import LookupTable

    screw = np.array([0.016, 0.016, 0.008])
    full_pack = Cell.load(DEFAULT_CELL.with_name("full_pack.yaml"))
    slots = DropoffSlots(full_pack, _nothing, table=LookupTable.default())
    slots.plan("screw", [screw] * 6, 6)
    got = [slots.take("screw", f"s{i}", screw) for i in range(6)]
    gap = set_down_gap_m([screw], THREE_FINGER_GRIPPER)
    assert slots.gaps["screw"] == pytest.approx(gap)
    for i, a in enumerate(got):
        for b in got[i + 1 :]:
            d = np.abs(a.center[:2] - b.center[:2]) - a.footprint  # edge to edge, per axis
            assert d.max() >= gap - 1e-9
    one = DropoffSlots(_cell(), _nothing, table=LookupTable.default())
    one.plan("busbar", [np.array([0.14, 0.03, 0.008])], 1)
    assert one.gaps["busbar"] == pytest.approx(set_down_gap_m([np.array([0.14, 0.03, 0.008])]))
