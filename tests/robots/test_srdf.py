"""The allowed-collision matrix: every pair it disables for a reason other than adjacency can
really never touch, whatever the joints do (checked on random configurations)."""

import numpy as np

from takeapart.planning.segments import segment_segment_distance
from takeapart.robots.urdf import disabled_collision_pairs, write_srdf
from takeapart.world.cell import Cell


def test_never_pairs_stay_apart(rng):
    cell = Cell.load()
    for robot in cell.robots:
        g = robot.geometry
        never = [(a, b) for a, b, why in disabled_collision_pairs() if why == "Never"]
        Q = rng.uniform(robot.params.lower, robot.params.upper, (800, 6))
        worst = {p: np.inf for p in never}
        for q in Q:
            a, b, r = g.capsules_world(robot.kinematics.link_poses(q))
            for la, lb in never:
                ia = np.flatnonzero(g.link_index == g.links.index(la))
                ib = np.flatnonzero(g.link_index == g.links.index(lb))
                d = (
                    segment_segment_distance(
                        a[ia][:, None], b[ia][:, None], a[ib][None], b[ib][None]
                    )
                    - r[ia][:, None]
                    - r[ib][None]
                )
                worst[(la, lb)] = min(worst[(la, lb)], float(d.min()))
        assert all(v > 0 for v in worst.values()), (robot.name, worst)


def test_srdf_lists_every_disabled_pair():
    text = write_srdf("r1", prefix="r1_")
    for a, b, why in disabled_collision_pairs():
        assert f'link1="r1_{a}" link2="r1_{b}" reason="{why}"' in text
