"""Which detections are parts set down already (`loop_model.at_dropoff`, `over_placed`): the
scan leaves them out of the pack's parts. The truth here is plane geometry worked out by hand
on an area and boxes placed relative to it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from takeapart.loop_model import at_dropoff, footprint_points, over_placed, set_down
from takeapart.perception.detection import Detection
from takeapart.world.cell import Box, Cell, Dropoff
from takeapart.world.transforms import pose

CELLS = Path(__file__).parents[1] / "fixtures" / "cells"


def _det(xy, yaw, extent=(0.30, 0.22, 0.035)):
    T = pose((xy[0], xy[1], 0.02), (0.0, 0.0, yaw))
    return Detection("leaf_cell", T, extent=extent)


def _cell_with_one_area(center, size, yaw):
    cell = Cell.load(CELLS / "five_modules.yaml")
    cell.dropoffs = {"leaf_cell": Dropoff("leaf_cell", np.array([*center, 0.0]), np.array(size),
                                          yaw)}  # fmt: skip
    return cell


def test_footprint_points_cover_the_turned_footprint():
    T = pose((1.0, 2.0, 0.0), (0.0, 0.0, np.pi / 2))
    pts = footprint_points(T, (0.4, 0.1, 0.02))
    assert pts.shape == (81, 2)
    # turned 90 deg: the 0.4 m side along world y, the 0.1 m side along x
    assert np.ptp(pts[:, 1]) > 0.3 and np.ptp(pts[:, 0]) < 0.1
    assert np.allclose(pts.mean(axis=0), [1.0, 2.0])
    assert footprint_points(T, None).tolist() == [[1.0, 2.0]]


def test_a_box_largely_on_a_turned_area_is_set_down_though_its_centre_is_off_it():
    yaw = 0.5
    cell = _cell_with_one_area((0.4, -0.3), (0.34, 1.0), yaw)
    ax = np.array([np.cos(yaw), np.sin(yaw)])  # the area's x axis: its 0.34 m side
    c = np.array([0.4, -0.3])
    # a 0.50 m long box along the area's x, its centre 0.22 m out (0.02 m past the edge and
    # the 3 cm margin): of its 0.50 m, 0.23 m lie on the area (with the margin), 46 %
    d = _det(c + 0.22 * ax, yaw, (0.50, 0.22, 0.035))
    assert cell.dropoff_for(d.position, margin=0.03) is None
    assert at_dropoff(cell, d)
    # the same box 0.12 m further out: 0.11 m of 0.50 m (22 %) on the area, a pack part
    assert not at_dropoff(cell, _det(c + 0.34 * ax, yaw, (0.50, 0.22, 0.035)))
    # turned 90 deg to it, centre 0.32 m out: its 0.22 m side spans 0.21-0.43 m from the
    # area's centre, none of it within the area's 0.17 m and the margin
    assert not at_dropoff(cell, _det(c + 0.32 * ax, yaw + np.pi / 2, (0.50, 0.22, 0.035)))
    # its centre on the area: set down whatever its size
    assert at_dropoff(cell, _det(c, yaw + 1.0, None))


def test_a_box_over_a_part_set_down_is_that_part_and_a_neighbour_is_not():
    placed = [
        Box("placed_a", pose((0.0, 0.0, 0.02), (0.0, 0.0, 0.0)), np.array([0.30, 0.22, 0.035]))
    ]
    # its centre on the part set down
    assert over_placed(_det((0.10, 0.05), 0.3), placed)
    # a box 0.50 m long whose centre is off the part but which covers half of it
    assert over_placed(_det((0.25, 0.0), 0.0, (0.50, 0.22, 0.035)), placed)
    # a part beside it, 5 cm clear of its side: not the part set down
    assert not over_placed(_det((0.0, 0.27), 0.0), placed)
    # covering a fifth of it (0.06 of 0.30 m): below the share, not that part
    assert not over_placed(_det((0.24, 0.0), 0.0, (0.30, 0.22, 0.035)), placed)
    # no extent: the centre decides
    assert not over_placed(_det((0.0, 0.3), 0.0, None), placed)


def test_set_down_is_either_rule():
    cell = _cell_with_one_area((2.0, 2.0), (0.3, 0.3), 0.0)
    placed = [
        Box("placed_a", pose((0.0, 0.0, 0.02), (0.0, 0.0, 0.0)), np.array([0.30, 0.22, 0.035]))
    ]
    assert set_down(cell, _det((2.0, 2.0), 0.0), [])
    assert set_down(cell, _det((0.0, 0.0), 0.0), placed)
    assert not set_down(cell, _det((1.0, 1.0), 0.0), placed)


def test_a_lost_part_fallen_onto_an_area_is_retaken_not_left_out():
    """A detection over an area is a part set down, unless a part of its class was lost on
    the way within its search gate and no part set down lies under it (a module dropped onto
    its own area: seen as set down, nobody retook it and it held the next module's slot)."""
    from takeapart.tasks.state import TrackedObject

    cell = _cell_with_one_area((2.0, 2.0), (0.8, 0.45), 0.0)
    placed = [Box("placed_a", pose((1.75, 2.0, 0.02)), np.array([0.22, 0.30, 0.035]))]

    def lost(xy, gate, label="leaf_cell"):
        return TrackedObject("leaf_cell_2", label, 2, "vacuum_gripper",
                             pose((xy[0], xy[1], 0.02)), search_gate_m=gate)  # fmt: skip

    fallen = _det((2.2, 1.95), 0.0)
    assert set_down(cell, fallen, placed)  # nothing lost: a part set down
    assert not set_down(cell, fallen, placed, [lost((2.25, 2.0), 0.6)])  # the lost part
    assert set_down(cell, fallen, placed, [lost((2.25, 2.0), None)])  # found: the usual rule
    assert set_down(cell, fallen, placed, [lost((3.0, 2.0), 0.6)])  # lost too far away
    assert set_down(cell, fallen, placed, [lost((2.25, 2.0), 0.6, "busbar")])  # another class
    # over the part set down there: that part seen again, whatever was lost
    assert set_down(cell, _det((1.75, 2.0), 0.0), placed, [lost((2.0, 2.0), 0.6)])
