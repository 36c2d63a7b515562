"""Planning-scene figures: one full distance query for both robots (own links, replica, static
cell, occupancy map), the fast conservative scene against the exact coal scene."""

from __future__ import annotations

import numpy as np

from takeapart.bench import Figure, median_time_s


def build_scenes(seed: int = 0):
    """Both robots' exact and fast scenes with the occupancy map of the fixed camera."""
    from takeapart.perception_bridge import occupancy_from_fixed_camera
    from takeapart.planning.scene import PlanningScene
    from takeapart.planning.sphere_scene import SphereScene
    from takeapart.world.cell import Cell
    from takeapart.world.sim import SimulatedCell

    cell = Cell.load()
    with SimulatedCell(cell) as sim:
        for r in cell.robots:
            sim.set_joint_positions(r.name, r.observation)
        occ, field = occupancy_from_fixed_camera(cell, sim)
    exact, fast = {}, {}
    centers = occ.occupied_centers()
    for r in cell.robots:
        e = PlanningScene(cell, r.name)
        f = SphereScene(cell, r.name)
        e.set_occupancy(centers, occ.resolution)
        f.set_field(field)
        for o in cell.robots:
            if o.name != r.name:
                e.set_joint_state(o.name, o.observation)
                f.set_joint_state(o.name, o.observation)
        exact[r.name], fast[r.name] = e, f
    return cell, exact, fast, occ


def figures(quick: bool) -> list[Figure]:
    cell, exact, fast, occ = build_scenes()
    rng = np.random.default_rng(1)
    qs = {r.name: r.observation + rng.normal(0, 0.3, (32, 6)) for r in cell.robots}
    repeats = 5 if quick else 15
    it = iter(range(10**9))

    def fast_both():
        k = next(it) % 32
        for name, s in fast.items():
            s.distances_batch(qs[name][k])

    def exact_both():
        k = next(it) % 32
        for name, s in exact.items():
            s.distances(qs[name][k])

    t_fast = median_time_s(fast_both, repeats, 20 if quick else 50)
    t_exact = median_time_s(exact_both, repeats, 5 if quick else 20)
    name0 = cell.robots[0].name
    Q = rng.uniform(-np.pi, np.pi, (256, 6))
    t_batch = median_time_s(lambda: fast[name0].distances_batch(Q), repeats, 3) / 256
    return [
        Figure(
            "distance_query_us",
            t_fast * 1e6,
            "us",
            "exact coal query (capsules, boxes, octree), both robots",
            t_exact * 1e6,
            note=f"both robots; map of {occ.n_occupied} voxels at {occ.resolution} m",
        ),
        Figure(
            "distance_query_batched_us_per_state",
            t_batch * 1e6,
            "us",
            "exact coal query, one robot",
            t_exact * 1e6 / len(exact),
        ),
    ]
