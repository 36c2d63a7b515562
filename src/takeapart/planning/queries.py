"""The cell's pick and place queries: goal frames, start configurations and the scene set-up.

Shared by `takeapart plan` and the planning benchmark so that both ask the same questions.

- pick: from the robot's current configuration (its observation configuration after a scan)
  to the *pre-grasp* pose: the top-down grasp of the part (`takeapart.grasping.top_down_grasp`)
  raised by `approach_m` (0.10 m) along world z. The last straight approach to the grasp is a
  Cartesian move of the execution layer, not a free-space plan.
- place: from the lifted grasp (the grasp raised by `lift_m`, 0.15 m: the execution layer
  lifts the part straight up out of the pack, as the demonstrations do by 12-18 cm; part
  attached to the tool; the valid IK branch nearest the observation configuration) to the
  pose that holds the part `approach_m` above its slot in the class's drop-off area (slot 0,
  tool z down).
- the scene: the other robots at their given configurations (by default their observation
  configurations: their arms over the table, as in the paper's case study I), the static
  cell, and the pack components as perception reported them. The components enter here as
  boxes (the detected pose and size), all but the target of a pick: its top face is where the
  tool goes. With an occupancy map instead, `without_target_voxels` removes the target's own
  voxels (centres inside its box grown by one voxel) before the map is built: the simple,
  documented allowed region for the goal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from takeapart.grasping import top_down_grasp
from takeapart.planning.problem import ProblemError, select_goal
from takeapart.planning.scene import PlanningScene
from takeapart.planning.sphere_scene import SphereScene
from takeapart.planning.validity import FastValidity
from takeapart.world.cell import Cell, Component

APPROACH_M = 0.10
LIFT_M = 0.15


def lifted(T: np.ndarray, dz: float) -> np.ndarray:
    out = np.array(T, dtype=float, copy=True)
    out[2, 3] += dz
    return out


def pick_goal(component: Component, approach_m: float = APPROACH_M) -> np.ndarray:
    """T_world_tcp of the pre-grasp above a part."""
    return lifted(top_down_grasp(component.T_world_part, component.size), approach_m)


def place_goal(
    cell: Cell, component: Component, slot: int = 0, approach_m: float = APPROACH_M
) -> np.ndarray:
    """T_world_tcp that holds the part `approach_m` above slot `slot` of its drop-off."""
    if component.label not in cell.dropoffs:
        raise KeyError(f"no drop-off area for class '{component.label}'")
    centre = cell.dropoffs[component.label].slot(slot, component.size)
    T_part = np.eye(4)
    T_part[:3, 3] = centre
    return lifted(top_down_grasp(T_part, component.size), approach_m)


def tcp_to_part(component: Component) -> np.ndarray:
    """T_tcp_part of a top-down grasp of the part (for attaching it to the tool)."""
    T_grasp = top_down_grasp(component.T_world_part, component.size)
    return np.linalg.inv(T_grasp) @ component.T_world_part


@dataclass
class QueryScenes:
    """The exact and the fast scene of one robot for one query."""

    exact: PlanningScene
    fast: SphereScene


def build_scenes(
    cell: Cell,
    robot: str,
    others: dict[str, np.ndarray] | None = None,
    *,
    target: Component | None = None,
    stage: str = "pick",
    components_as_boxes: bool = True,
) -> QueryScenes:
    """Scenes for `robot`: other robots at `others` (default: observation), components as
    boxes (the target excluded), the target attached to the tool for `place`."""
    exact, fast = PlanningScene(cell, robot), SphereScene(cell, robot)
    for r in cell.robots:
        if r.name == robot:
            continue
        q = (others or {}).get(r.name)
        if q is None:
            q = r.observation if r.observation is not None else r.home
        exact.set_joint_state(r.name, q)
        fast.set_joint_state(r.name, q)
    if components_as_boxes:
        for c in cell.components:
            if target is not None and c.id == target.id:
                continue
            exact.add_box(c.as_box())
            fast.add_box(c.as_box())
    if stage == "place" and target is not None:
        T = tcp_to_part(target)
        exact.attach(target.id, target.size, T)
        fast.attach(target.id, target.size, T)
    return QueryScenes(exact, fast)


def without_target_voxels(
    centers: np.ndarray, component: Component, voxel: float = 0.03
) -> np.ndarray:
    """Occupied voxel centres minus those inside the target's box grown by one voxel."""
    P = np.asarray(centers, dtype=float).reshape(-1, 3)
    T = component.T_world_part
    local = (P - T[:3, 3]) @ T[:3, :3]
    inside = np.all(np.abs(local) <= 0.5 * np.asarray(component.size) + voxel, axis=1)
    return P[~inside]


def start_configuration(
    cell: Cell,
    robot: str,
    stage: str,
    target: Component,
    validity: FastValidity,
    lift_m: float = LIFT_M,
) -> np.ndarray:
    """q_s of the standard query: the observation configuration (pick), or the lifted grasp
    (place: the grasp lifted by `lift_m`, the valid IK branch nearest the observation
    configuration by the goal rule of `takeapart.planning.problem`, with the part held).
    Raises `ProblemError('start_invalid', ...)` when the lifted grasp has no valid branch."""
    r = cell.robot(robot)
    q_obs = r.observation if r.observation is not None else r.home
    if stage == "pick":
        return np.array(q_obs, dtype=float)
    T = lifted(top_down_grasp(target.T_world_part, target.size), lift_m)
    try:
        return select_goal(r, validity, T, q_obs).q_goal
    except ProblemError as exc:
        raise ProblemError("start_invalid", f"lifted grasp of {target.id}: {exc.message}") from None
