"""Reactive-execution figures: the collision monitor's rate for both robots, and the rate at
which the fixed camera's depth frames go into the workspace map (with its distance field)."""

from __future__ import annotations

import time

import numpy as np

from takeapart.bench import Figure, median_time_s


def figures(quick: bool) -> list[Figure]:
    from takeapart.execution.monitor import CollisionMonitor
    from takeapart.perception.workspace import WorkspaceMap
    from takeapart.planning.scene import PlanningScene
    from takeapart.planning.sphere_scene import SphereScene
    from takeapart.world.cell import Cell
    from takeapart.world.sim import SimulatedCell

    cell = Cell.load()
    sim = SimulatedCell(cell)
    for r in cell.robots:
        sim.set_joint_positions(r.name, r.observation)
    frame = sim.render_fixed_camera(shadow=False)
    wmap = WorkspaceMap(cell)
    joints = {r.name: r.observation for r in cell.robots}
    wmap.integrate(frame.depth, frame.intrinsics, frame.T_world_camera, joints)
    monitors, exact_scenes = {}, {}
    for r in cell.robots:
        fast, exact = SphereScene(cell, r.name), PlanningScene(cell, r.name)
        m = CollisionMonitor(r.name, fast, exact)
        m.update_map(wmap.field, wmap.occupied_centers(), wmap.resolution)
        monitors[r.name], exact_scenes[r.name] = m, exact
    rng = np.random.default_rng(3)
    # both arms over the pack, moving: joint states around their observation poses
    states = [
        {r.name: r.observation + rng.normal(0, 0.05, 6) for r in cell.robots} for _ in range(64)
    ]
    it = iter(range(10**9))

    def cycle():
        js = states[next(it) % 64]
        for name, m in monitors.items():
            m.update_joint_states(js)
            m.check(js[name])

    def exact_cycle():
        js = states[next(it) % 64]
        for name, e in exact_scenes.items():
            for other, q in js.items():
                if other != name:
                    e.set_joint_state(other, q)
            e.distances(js[name])

    repeats = 5 if quick else 15
    t_fast = median_time_s(cycle, repeats, 20 if quick else 100)
    t_exact = median_time_s(exact_cycle, repeats, 5 if quick else 20)

    def integrate():
        wmap.integrate(frame.depth, frame.intrinsics, frame.T_world_camera, joints)

    def render_and_integrate():
        f = sim.render_fixed_camera(shadow=False)
        wmap.integrate(f.depth, f.intrinsics, f.T_world_camera, joints)

    t_int = median_time_s(integrate, repeats, 2 if quick else 5)
    t0 = time.perf_counter()
    t_rend = median_time_s(render_and_integrate, max(3, repeats // 3), 1)
    _ = time.perf_counter() - t0
    sim.close()
    w, h = frame.intrinsics.width, frame.intrinsics.height
    return [
        Figure(
            "monitor_rate_hz",
            1.0 / t_fast,
            "Hz",
            "the same cycle on the exact coal scene (the paper's planning-scene query)",
            1.0 / t_exact,
            note="both robots: replica update + distance query + decision per cycle",
        ),
        Figure(
            "cell_map_rate_hz",
            1.0 / t_int,
            "Hz",
            "with the simulator's rendering of the frame counted in",
            1.0 / t_rend,
            note=f"{w}x{h} depth frames into the map + distance-field update, robots filtered",
        ),
    ]
