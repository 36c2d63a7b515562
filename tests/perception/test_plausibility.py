"""Detections that cannot be parts of the pack, and one class per place
(`takeapart.perception.plausibility`)."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from takeapart.perception.detection import Detection
from takeapart.perception.plausibility import (
    SIZE_ALLOWANCE_M,
    SIZE_FACTOR,
    class_sizes,
    implausible,
    one_class_per_place,
    one_part_per_place,
)
from takeapart.world.transforms import pose

PARTS = [
    SimpleNamespace(label="leaf_cell", size=(0.22, 0.30, 0.035)),
    SimpleNamespace(label="leaf_cell", size=(0.22, 0.30, 0.035)),
    SimpleNamespace(label="leaf_cell", size=(0.20, 0.32, 0.035)),
    SimpleNamespace(label="busbar", size=(0.14, 0.03, 0.008)),
    SimpleNamespace(label="cable", size=(0.30, 0.022, 0.022)),
]


def _det(label, z, extent):
    return Detection(label, pose((0.1, 0.2, z), (0.0, 0.0, 0.3)), 0.5, "a", extent=extent)


def test_each_distinct_size_of_each_class_sorted():
    sizes = class_sizes(PARTS)
    assert len(sizes["leaf_cell"]) == 2
    np.testing.assert_allclose(sizes["leaf_cell"][0], [0.30, 0.22, 0.035])
    np.testing.assert_allclose(sizes["busbar"][0], [0.14, 0.03, 0.008])


def test_a_module_on_the_floor_or_twice_too_large_is_no_part_and_a_partial_view_is():
    sizes = class_sizes(PARTS)
    # the measured false positive: 0.709 x 0.476 m, 0.8 m below the table top
    floor = _det("leaf_cell", -0.8, (0.709, 0.476, 0.0))
    assert "below the pack's support" in implausible(floor, sizes, 0.0)
    large = _det("leaf_cell", 0.028, (0.709, 0.476, 0.035))
    assert "too large for its class" in implausible(large, sizes, 0.0)
    # the sides are compared sorted: a module turned 90 degrees, or on its side, is a module
    assert implausible(_det("leaf_cell", 0.028, (0.22, 0.30, 0.035)), sizes, 0.0) is None
    assert implausible(_det("leaf_cell", 0.15, (0.30, 0.035, 0.22)), sizes, 0.0) is None
    # a partial view, an unmeasured height or extent, a part dropped on the table beside a
    # pack standing 3 cm up
    assert implausible(_det("leaf_cell", 0.028, (0.10, 0.05, 0.035)), sizes, 0.0) is None
    assert implausible(_det("leaf_cell", 0.028, (0.30, 0.22, 0.0)), sizes, 0.0) is None
    assert implausible(_det("leaf_cell", 0.028, None), sizes, 0.0) is None
    assert implausible(_det("busbar", 0.004, (0.14, 0.03, 0.008)), sizes, 0.03) is None
    # the bound, by hand: 1.5 x 0.14 + 0.005 m
    edge = SIZE_FACTOR * 0.14 + SIZE_ALLOWANCE_M
    assert implausible(_det("busbar", 0.014, (edge - 1e-6, 0.03, 0.008)), sizes, 0.0) is None
    assert implausible(_det("busbar", 0.014, (edge + 1e-6, 0.03, 0.008)), sizes, 0.0)


def test_a_piece_of_a_cable_is_no_busbar_and_a_class_the_cell_lacks_is_no_part():
    sizes = class_sizes(PARTS)
    # the measured case: 0.163 x 0.028 m and 21 mm thick, called a busbar (8 mm thick)
    piece = _det("busbar", 0.021, (0.163, 0.028, 0.021))
    assert "too large for its class" in implausible(piece, sizes, 0.0)
    assert implausible(_det("cable", 0.021, (0.163, 0.028, 0.021)), sizes, 0.0) is None
    no_busbars = class_sizes([p for p in PARTS if p.label != "busbar"])
    real = _det("busbar", 0.014, (0.14, 0.03, 0.008))
    assert "no part of this class" in implausible(real, no_busbars, 0.0)


@pytest.mark.parametrize("z", [-0.051, -0.3])
def test_below_the_support_by_more_than_the_bound(z):
    assert implausible(_det("busbar", z, (0.14, 0.03, 0.008)), class_sizes(PARTS), 0.0)


def _at(label, xyz, yaw, extent, score):
    T = pose(xyz, (0.0, 0.0, yaw))
    return Detection(label=label, T_world_obj=T, score=score, camera="a", extent=extent)


def test_one_class_per_place_and_a_screw_on_a_module_stays():
    # a cable (0.59) and its end, 10 cm along it, called a service plug at 0.28
    cable = _at("cable", (0.0, 0.0, 0.021), 0.6, (0.30, 0.029, 0.021), 0.59)
    along = np.array([np.cos(0.6), np.sin(0.6), 0.0]) * 0.10
    piece = _at("service_plug", tuple(along + [0, 0, 0.021]), 0.6, (0.06, 0.027, 0.021), 0.28)
    # a busbar 10 cm beside the cable, on the tray floor (its top 13 mm below the cable's)
    beside = np.array([-np.sin(0.6), np.cos(0.6), 0.0]) * 0.10
    busbar = _at("busbar", tuple(beside + [0, 0, 0.014]), 0.6, (0.14, 0.03, 0.008), 0.87)
    # a screw on a module: its centre on the module's footprint, its top 8 mm above the module's
    module = _at("leaf_cell", (0.5, 0.0, 0.0275), 0.0, (0.30, 0.22, 0.035), 0.95)
    screw = _at("screw", (0.45, 0.08, 0.049), 0.0, (0.012, 0.012, 0.008), 0.4)
    kept = one_class_per_place([piece, cable, busbar, module, screw])
    assert [d.label for d in kept] == ["cable", "busbar", "leaf_cell", "screw"]
    # the higher score wins whichever is the larger
    kept = one_class_per_place([replace(cable, score=0.2), replace(piece, score=0.9)])
    assert [d.label for d in kept] == ["service_plug"]


def test_one_part_per_place_keeps_the_whole_part_not_its_piece():
    """The measured case: the cable seen whole (0.293 m) and a 0.113 m piece of it with no
    height, 8 cm along it; a second cable 10 cm away stays."""
    sizes = class_sizes(PARTS)
    whole = Detection("cable", pose((0.02, -0.19, 0.02)), 0.4, "a", extent=(0.293, 0.028, 0.021))
    piece = Detection("cable", pose((0.10, -0.19, 0.0305)), 0.6, "a", extent=(0.113, 0.033, 0.0))
    other = Detection("cable", pose((0.02, -0.09, 0.02)), 0.5, "a", extent=(0.29, 0.022, 0.021))
    assert one_part_per_place([piece, whole, other], sizes) == [whole, other]
    # two modules side by side seen as one long box and one of them alone: the one module kept
    one = Detection("leaf_cell", pose((0.0, 0.0, 0.02)), 0.5, "a", extent=(0.30, 0.22, 0.035))
    two = Detection("leaf_cell", pose((0.0, 0.12, 0.02)), 0.7, "a", extent=(0.30, 0.48, 0.035))
    assert one_part_per_place([two, one], sizes) == [one]
    assert one_part_per_place([one], sizes) == [one]
