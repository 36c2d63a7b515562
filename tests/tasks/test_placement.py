"""The drop-off placement planner: capacities worked by hand, full areas found before any part
moves, occupied places left out, and (hypothesis) slots that never overlap and stay inside."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.tasks.placement import AreaFull, footprint_of, place_yaw, plan_slots

LEAF = np.array([0.22, 0.30, 0.035])


def test_the_default_leaf_cell_area_holds_three_modules_side_by_side():
    # 0.76 m holds floor((0.76 + 0.03) / (0.22 + 0.03)) = 3 short sides, 0.45 m one long side
    plan = plan_slots(
        "leaf_cell", np.array([0.31, -0.575, 0.0]), np.array([0.76, 0.45]), [LEAF] * 3
    )
    assert len(plan) == 3 and plan.capacity == 3
    xs = sorted(s.center[0] for s in plan.slots)
    assert np.allclose(np.diff(xs), (0.76 - 0.22) / 2)  # spread, the outer ones at the edges
    assert all(abs(abs(s.yaw) - np.pi / 2) < 1e-12 for s in plan.slots)  # long side along y


def test_a_fourth_module_is_an_error_at_the_start_not_a_stack():
    with pytest.raises(AreaFull, match=r"holds 3 parts .* 4 must go there"):
        plan_slots("leaf_cell", np.zeros(3), np.array([0.76, 0.45]), [LEAF] * 4)


def test_the_largest_detected_part_sizes_the_slots():
    sizes = [np.array([0.10, 0.02, 0.01]), np.array([0.14, 0.03, 0.008])]
    assert np.allclose(footprint_of(sizes), [0.14, 0.03])
    # 0.20 along the long side: one; across: floor(0.23 / 0.06) = 3 -> 3 places
    plan = plan_slots("busbar", np.zeros(3), np.array([0.20, 0.20]), sizes)
    assert plan.capacity == 3


def test_occupied_places_are_dropped_and_counted():
    blocked_x = -0.76 / 2 + 0.22 / 2  # the first grid place's centre

    def occupied(p: np.ndarray) -> np.ndarray:
        return np.abs(p[:, 0] - blocked_x) < 0.05

    plan = plan_slots("leaf_cell", np.zeros(3), np.array([0.76, 0.45]), [LEAF] * 2,
                      occupied=occupied)  # fmt: skip
    assert len(plan) == 2 and plan.occupied == 1
    assert all(abs(s.center[0] - blocked_x) > 0.1 for s in plan.slots)
    with pytest.raises(AreaFull, match="1 of them occupied"):
        plan_slots("leaf_cell", np.zeros(3), np.array([0.76, 0.45]), [LEAF] * 3,
                   occupied=occupied)  # fmt: skip


def test_a_turned_area_turns_its_slots():
    a = plan_slots("x", np.array([1.0, 2.0, 0.1]), np.array([0.76, 0.45]), [LEAF] * 3)
    b = plan_slots("x", np.array([1.0, 2.0, 0.1]), np.array([0.76, 0.45]), [LEAF] * 3,
                   yaw=np.pi / 2)  # fmt: skip
    for sa, sb in zip(a.slots, b.slots, strict=True):
        da = sa.center[:2] - [1.0, 2.0]
        assert np.allclose(sb.center[:2] - [1.0, 2.0], [-da[1], da[0]])
        assert sb.center[2] == 0.1


def test_the_set_down_yaw_is_the_slot_yaw_or_its_half_turn_nearest_now():
    assert place_yaw(0.0, 0.1) == 0.0
    assert abs(place_yaw(0.0, 3.0) - np.pi) < 1e-12 or abs(place_yaw(0.0, 3.0) + np.pi) < 1e-12
    assert abs(place_yaw(np.pi / 2, -1.4) + np.pi / 2) < 1e-12


@settings(max_examples=60, deadline=None)
@given(
    sx=st.floats(0.1, 1.2),
    sy=st.floats(0.1, 1.2),
    yaw=st.floats(-np.pi, np.pi),
    parts=st.lists(
        st.tuples(st.floats(0.04, 0.35), st.floats(0.04, 0.35), st.floats(0.005, 0.1)),
        min_size=1,
        max_size=6,
    ),
    gap=st.floats(0.0, 0.05),
)
def test_slots_never_overlap_keep_the_gap_and_stay_inside(sx, sy, yaw, parts, gap):
    sizes = [np.array(p) for p in parts]
    try:
        plan = plan_slots("p", np.zeros(3), np.array([sx, sy]), sizes, yaw=yaw, gap_m=gap)
    except AreaFull:
        # then no orientation holds them: check the count by hand
        fp = footprint_of(sizes)
        for a, b in ((fp[0], fp[1]), (fp[1], fp[0])):
            n = np.floor((sx + gap) / (a + gap) + 1e-9) * np.floor((sy + gap) / (b + gap) + 1e-9)
            assert n < len(sizes)
        return
    assert len(plan) >= len(sizes)
    c, s = np.cos(-yaw), np.sin(-yaw)
    for sl in plan.slots:
        local = sl.corners() @ np.array([[c, -s], [s, c]]).T  # back into the area's frame
        assert np.all(np.abs(local[:, 0]) <= sx / 2 + 1e-9)
        assert np.all(np.abs(local[:, 1]) <= sy / 2 + 1e-9)
    # all slots share one orientation: in the area's frame two footprints grown by half the
    # gap on every side must be apart along x or along y (touching allowed)
    R = np.array([[c, -s], [s, c]])
    local_c = np.array([sl.center[:2] for sl in plan.slots]) @ R.T
    turned = abs(np.sin(plan.slots[0].yaw - yaw)) > 0.5
    fp = plan.slots[0].footprint[::-1] if turned else plan.slots[0].footprint
    dx = np.abs(local_c[:, None, 0] - local_c[None, :, 0])
    dy = np.abs(local_c[:, None, 1] - local_c[None, :, 1])
    apart = (dx >= fp[0] + gap - 1e-9) | (dy >= fp[1] + gap - 1e-9)
    np.fill_diagonal(apart, True)
    assert apart.all()
