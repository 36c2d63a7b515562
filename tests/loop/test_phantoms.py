"""A localised box that lies inside an arm (where its joint states put it) is a phantom, not a
known object: kept, it would make that arm's own configuration invalid for every plan."""

from __future__ import annotations

import numpy as np

from takeapart.loop_model import outside_the_arms
from takeapart.world.cell import Box, Cell
from takeapart.world.transforms import pose


def test_a_box_through_an_arm_is_dropped_and_a_part_on_the_tray_kept():
    cell = Cell.load()
    arms = [(r, r.observation) for r in cell.robots]
    r = cell.robots[0]
    shoulder = r.kinematics.link_poses(r.observation)[1][:3, 3]  # a point on the arm's chain
    ghost = Box("seen_ghost", pose(shoulder), np.array([0.22, 0.30, 0.035]))
    part = cell.components[0]
    real = Box("seen_part", part.T_world_part, part.size)
    told = []
    kept = outside_the_arms([ghost, real], arms, told.append)
    assert [b.name for b in kept] == ["seen_part"]
    assert [b.name for b in told] == ["seen_ghost"]
    # a box clear of every arm stays
    near = Box("seen_near", pose(shoulder + [0.0, 0.0, 0.5]), np.array([0.05, 0.05, 0.05]))
    assert [b.name for b in outside_the_arms([near], arms)] == ["seen_near"]


def test_a_detection_through_an_arm_never_becomes_a_task():
    """`LoopViews._outside_arms` on detections, before the task book sees them: an arm's link
    seen as a module (measured on a random cell, a 'leaf cell' at a robot's base) made a task
    that no robot reached and that held every later class back."""
    from takeapart.loop_views import LoopViews
    from takeapart.perception.detection import Detection

    cell = Cell.load()
    arms = [(r, r.observation) for r in cell.robots]
    r = cell.robots[0]
    shoulder = r.kinematics.link_poses(r.observation)[1][:3, 3]
    part = cell.components[0]
    ghost = Detection("leaf_cell", pose(shoulder), 0.5, "a", extent=(0.22, 0.30, 0.035))
    real = Detection(part.label, part.T_world_part, 0.9, "a", extent=tuple(part.size))
    unmeasured = Detection("screw", pose(shoulder + [0.0, 0.0, 0.5]), 0.5, "a")
    events = []
    views = LoopViews()
    views._event = lambda robot, kind, detail: events.append((kind, detail))
    kept = views._outside_arms([ghost, real, unmeasured], arms)
    assert kept == [real, unmeasured]
    assert [k for k, _ in events] == ["phantom"] and events[0][1].startswith("leaf_cell at")
