"""The layered render of a fixed camera is the full render: the same depth, labels and
colours, bit for bit, while arms move, a part is carried, set down and removed, and an
obstacle drifts through; and a layer that did not change is not drawn again."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from takeapart.world.cell import Box, Cell
from takeapart.world.layered_render import LayeredRenderer
from takeapart.world.sim import SimulatedCell
from takeapart.world.transforms import pose

CELLS = Path(__file__).resolve().parents[1] / "fixtures" / "cells"


def _same(lr: LayeredRenderer, sim: SimulatedCell) -> None:
    for cam in sim.cell.cameras:
        a = lr.render(cam.name, cam.T_world_camera, cam.intrinsics)
        b = sim.render_fixed_camera(cam.name, shadow=False)
        np.testing.assert_array_equal(a.depth, b.depth)
        np.testing.assert_array_equal(a.segmentation, b.segmentation)
        np.testing.assert_array_equal(a.rgb, b.rgb)
        assert a.labels == b.labels


@pytest.mark.parametrize("config", [None, CELLS / "three_robots.yaml"])
def test_layers_give_the_full_render_bit_for_bit(config):
    cell = Cell.load(config)
    rng = np.random.default_rng(5)
    with SimulatedCell(cell) as sim:
        lr = LayeredRenderer(sim)
        try:
            robots = [r.name for r in cell.robots]
            part = cell.components[0].id
            crate = Box(
                "crate", pose((0.0, 0.3, 1.1)), np.array([0.2, 0.2, 0.2]), (0.9, 0.2, 0.1, 1)
            )
            for k in range(14):
                for r in cell.robots[: 1 + k % len(robots)]:  # one arm, then several
                    sim.set_joint_positions(r.name, r.observation + rng.uniform(-0.5, 0.5, 6))
                if k == 3:
                    sim.attach(part, robots[0])  # carried: it moves with the arm now
                if k == 6:
                    sim.detach(part)  # set down where it is
                if k == 8:
                    sim.add_obstacle(crate)
                if k >= 8:
                    T = pose((0.05 * k - 0.5, 0.3, 1.1))
                    sim.set_body_pose("crate", T)
                if k == 11:
                    sim.remove_body(part)
                _same(lr, sim)
        finally:
            lr.close()


def test_a_layer_that_did_not_change_is_not_drawn_again():
    cell = Cell.load()
    with SimulatedCell(cell) as sim:
        lr = LayeredRenderer(sim)
        try:
            cam = cell.cameras[0]
            r1, r2 = cell.robots[0], cell.robots[1]
            lr.render(cam.name, cam.T_world_camera, cam.intrinsics)  # every layer once
            sim.set_joint_positions(r1.name, r1.observation)
            lr.render(cam.name, cam.T_world_camera, cam.intrinsics)  # each arm's own layer
            n = lr.layer_renders
            for k in range(5):  # only r1 moves: only its layer is drawn
                sim.set_joint_positions(r1.name, r1.observation + 0.05 * (k + 1))
                lr.render(cam.name, cam.T_world_camera, cam.intrinsics)
            assert lr.layer_renders == n + 5
            n = lr.layer_renders
            for k in range(5):  # both move: drawn together, one render a frame
                sim.set_joint_positions(r1.name, r1.observation - 0.05 * (k + 1))
                sim.set_joint_positions(r2.name, r2.observation - 0.05 * (k + 1))
                lr.render(cam.name, cam.T_world_camera, cam.intrinsics)
            assert lr.layer_renders == n + 5
            _same(lr, sim)
        finally:
            lr.close()
