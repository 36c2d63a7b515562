"""What varies between trials (issue 17): each part's pose within the fixture tolerance, drawn
from the trial's seed, in the simulated world only (the cell model keeps the nominal poses;
the loop learns the real ones through its cameras)."""

import numpy as np
import pytest

from takeapart.world.cell import Box, Cell
from takeapart.world.transforms import pose
from takeapart.world.variation import PartTolerance, boxes_overlap, varied_world, vary_parts


@pytest.fixture(scope="module")
def cell():
    return Cell.load()


def _yaw(T) -> float:
    return float(np.arctan2(T[1, 0], T[0, 0]))


def _offsets(cell, parts):
    """(dx, dy, dz, dyaw_deg, tilt) of every part against the cell's nominal pose."""
    out = []
    for c, p in zip(cell.components, parts, strict=True):
        d = p.T_world_part[:3, 3] - c.T_world_part[:3, 3]
        dyaw = np.degrees(_yaw(p.T_world_part) - _yaw(c.T_world_part))
        tilt = abs(p.T_world_part[2, 2] - 1.0)
        out.append((*d, (dyaw + 180) % 360 - 180, tilt))
    return np.array(out)


def test_seeds_vary_the_poses_within_the_tolerance(cell):
    tol = PartTolerance()
    draws = {s: vary_parts(cell, np.random.default_rng([s, 17]), tol) for s in range(6)}
    for parts, record in draws.values():
        off = _offsets(cell, parts)
        assert np.all(np.abs(off[:, :2]) <= tol.xy_m + 1e-12)
        assert np.all(np.abs(off[:, 2]) < 1e-12) and np.all(off[:, 4] < 1e-12)  # level
        assert np.all(np.abs(off[:, 3]) <= tol.yaw_deg + 1e-9)
        # the record says what was drawn
        np.testing.assert_allclose([r["dx_mm"] for r in record], 1000 * off[:, 0], atol=1e-9)
        np.testing.assert_allclose([r["dyaw_deg"] for r in record], off[:, 3], atol=1e-9)
        # no part overlaps another or the tray
        boxes = [p.as_box() for p in parts]
        static = [b for b in cell.static if not b.mount_for]
        assert not any(boxes_overlap(a, b) for i, a in enumerate(boxes) for b in boxes[i + 1:])
        assert not any(boxes_overlap(a, b) for a in boxes for b in static)
    # different seeds, different poses; the same seed, the same poses
    offs = [_offsets(cell, draws[s][0]) for s in range(6)]
    assert all(np.abs(offs[i] - offs[j]).max() > 1e-4 for i in range(6) for j in range(i))
    again, _ = vary_parts(cell, np.random.default_rng([3, 17]), tol)
    np.testing.assert_array_equal(_offsets(cell, again), offs[3])
    # the draws use the tolerance, not a corner of it
    allxy = np.concatenate([o[:, :2].ravel() for o in offs])
    assert allxy.min() < -tol.xy_m / 2 and allxy.max() > tol.xy_m / 2


def test_the_overlap_test():
    a = Box("a", pose((0.0, 0.0, 0.0)), np.array([0.1, 0.1, 0.1]))
    assert boxes_overlap(a, Box("b", pose((0.09, 0.0, 0.0)), np.array([0.1, 0.1, 0.1])))
    assert not boxes_overlap(a, Box("b", pose((0.105, 0.0, 0.0)), np.array([0.1, 0.1, 0.1])))
    # turned by 45 deg, its corner reaches in (0.11 - 0.0707 < 0.05); at 0.13 it does not
    for x, hit in ((0.11, True), (0.13, False)):
        turned = Box("b", pose((x, 0.0, 0.0), (0.0, 0.0, np.pi / 4)), np.array([0.1] * 3))
        assert boxes_overlap(a, turned) == hit


def test_a_draw_into_a_neighbour_is_drawn_again(cell):
    # a tolerance wider than the gaps between the modules: some draws overlap and are redrawn
    tol = PartTolerance(xy_m=0.03, yaw_deg=5.0)
    redraws = 0
    for s in range(4):
        parts, record = vary_parts(cell, np.random.default_rng([s, 17]), tol)
        redraws += sum(r["redraws"] for r in record)
        boxes = [p.as_box() for p in parts]
        static = [b for b in cell.static if not b.mount_for]
        assert not any(boxes_overlap(a, b) for i, a in enumerate(boxes) for b in boxes[i + 1:])
        assert not any(boxes_overlap(a, b) for a in boxes for b in static)
    assert redraws > 0


def test_only_the_world_moves(cell):
    nominal = {c.id: c.T_world_part.copy() for c in cell.components}
    world, record = varied_world(cell, np.random.default_rng([5, 17]))
    try:
        for c in cell.components:
            np.testing.assert_array_equal(c.T_world_part, nominal[c.id])  # the model: nominal
            r = next(r for r in record if r["id"] == c.id)
            T = world.body_pose(c.id)  # the world: moved by what the record says
            d = 1000 * (T[:3, 3] - nominal[c.id][:3, 3])
            np.testing.assert_allclose(d[:2], [r["dx_mm"], r["dy_mm"]], atol=1e-3)
            assert np.hypot(*d[:2]) > 0.01
        assert Cell.load().component(cell.components[0].id).T_world_part.tolist() == \
            nominal[cell.components[0].id].tolist()  # fmt: skip
    finally:
        world.close()
