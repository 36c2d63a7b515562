"""A varied world (issue 17, `world.variation`) reaches the loop only through its cameras: the
parts' poses the loop believes after its first scan follow the world's, not the cell model's
nominal ones, and the model itself is not changed."""

import numpy as np

from takeapart.loop import DisassemblyLoop
from takeapart.sim.runtime import SimRuntime
from takeapart.world.cell import Cell
from takeapart.world.variation import PartTolerance, varied_world


def test_the_loop_learns_the_varied_poses_through_its_cameras():
    cell = Cell.load()
    nominal = {c.id: c.T_world_part[:3, 3].copy() for c in cell.components}
    # wider than the fixture tolerance, so that the two hypotheses are far apart
    world, _ = varied_world(cell, np.random.default_rng([1, 17]), PartTolerance(0.015, 4.0))
    truth = {c.id: world.body_pose(c.id)[:3, 3].copy() for c in cell.components}
    runtime = SimRuntime(cell, sim=world, q0={r.name: r.observation for r in cell.robots})
    loop = DisassemblyLoop(cell, "gmm", 0, record=False, runtime=runtime)
    try:
        runtime.seal()  # the loop reads nothing of the world but through its interfaces
        loop.ex.scan()
        loop.scan()
        to_truth, to_nominal = [], []
        for o in loop.book.objects:
            cid = loop.cell_ids.get(o.id)
            if cid is None:
                continue
            to_truth.append(np.linalg.norm((o.position - truth[cid])[:2]))
            to_nominal.append(np.linalg.norm((o.position - nominal[cid])[:2]))
        assert len(to_truth) == len(cell.components)
        assert all(t < n for t, n in zip(to_truth, to_nominal, strict=True))
        assert np.median(to_truth) < 0.003 < np.median(to_nominal)
        for c in cell.components:  # the model keeps the nominal poses
            np.testing.assert_array_equal(c.T_world_part[:3, 3], nominal[c.id])
    finally:
        loop.close()
