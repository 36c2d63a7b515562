"""Detections that cannot be parts of the pack (`takeapart.perception.plausibility`)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from takeapart.perception.detection import Detection
from takeapart.perception.plausibility import SIZE_FACTOR, class_sides, implausible
from takeapart.world.transforms import pose

PARTS = [
    SimpleNamespace(label="leaf_cell", size=(0.22, 0.30, 0.035)),
    SimpleNamespace(label="leaf_cell", size=(0.20, 0.32, 0.035)),
    SimpleNamespace(label="busbar", size=(0.14, 0.03, 0.008)),
]


def _det(label, z, extent):
    return Detection(label, pose((0.1, 0.2, z), (0.0, 0.0, 0.3)), 0.5, "a", extent=extent)


def test_the_largest_sides_of_each_class_side_by_side():
    sides = class_sides(PARTS)
    np.testing.assert_allclose(sides["leaf_cell"], [0.32, 0.22])
    np.testing.assert_allclose(sides["busbar"], [0.14, 0.03])


def test_a_module_on_the_floor_or_twice_too_large_is_no_part_and_a_partial_view_is():
    sides = class_sides(PARTS)
    # the measured false positive: 0.709 x 0.476 m, 0.8 m below the table top
    floor = _det("leaf_cell", -0.8, (0.709, 0.476, 0.0))
    assert "below the pack's support" in implausible(floor, sides, 0.0)
    large = _det("leaf_cell", 0.028, (0.709, 0.476, 0.035))
    assert "over 1.5 times" in implausible(large, sides, 0.0)
    # the sides are compared sorted: a module turned 90 degrees is the same module
    assert implausible(_det("leaf_cell", 0.028, (0.22, 0.30, 0.035)), sides, 0.0) is None
    # a partial view, a part of the size, just under the bound, a class the cell lacks,
    # an unmeasured extent, a part dropped on the table beside a pack standing 3 cm up
    assert implausible(_det("leaf_cell", 0.028, (0.10, 0.05, 0.035)), sides, 0.0) is None
    edge = SIZE_FACTOR * 0.14 - 1e-6
    assert implausible(_det("busbar", 0.014, (edge, 0.03, 0.008)), sides, 0.0) is None
    assert implausible(_det("busbar", 0.014, (edge + 2e-6, 0.03, 0.008)), sides, 0.0)
    assert implausible(_det("cable", 0.02, (0.9, 0.03, 0.02)), sides, 0.0) is None
    assert implausible(_det("leaf_cell", 0.028, None), sides, 0.0) is None
    assert implausible(_det("busbar", 0.004, (0.14, 0.03, 0.008)), sides, 0.03) is None


@pytest.mark.parametrize("z", [-0.051, -0.3])
def test_below_the_support_by_more_than_the_bound(z):
    assert implausible(_det("busbar", z, (0.14, 0.03, 0.008)), class_sides(PARTS), 0.0)
