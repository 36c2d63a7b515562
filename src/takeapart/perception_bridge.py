"""Where the simulated world feeds perception: render the fixed depth camera and integrate it.

Lives beside `loop.py` (the world and the planner meet there, not inside either layer).
"""

from __future__ import annotations

from takeapart.perception.workspace import WorkspaceMap
from takeapart.world.cell import Cell
from takeapart.world.sim import SimulatedCell


def integrate_fixed_camera(sim: SimulatedCell, wmap: WorkspaceMap, camera: str | None = None):
    """Render the fixed camera and integrate the frame, filtering the robots at their current
    joint states and the parts they hold."""
    frame = sim.render_fixed_camera(camera, shadow=False)
    joints = {r.name: sim.joint_positions(r.name) for r in sim.cell.robots}
    held = sim.held_parts()
    return wmap.integrate(frame.depth, frame.intrinsics, frame.T_world_camera, joints, held)


def occupancy_from_fixed_camera(cell: Cell, sim: SimulatedCell) -> tuple:
    """A fresh workspace map from one frame of the fixed camera: (map, distance field)."""
    wmap = WorkspaceMap(cell)
    integrate_fixed_camera(sim, wmap)
    return wmap.map, wmap.field
