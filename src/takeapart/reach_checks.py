"""Can a robot reach a pose, free of collision? The reach questions of the self-checks
(`takeapart.cell_checks`) and of the random cells' drop-off placement (`random_cell`): the
loop's pick and set-down poses, each asked as the run will ask it, with the other robots at
their observation poses and, at a set-down, the part in the tool.

A robot reaches a pose only on its working branch: the IK branch (`branch_signs`: wrist,
elbow, shoulder) of its observation pose. Under the run's condition-number limit
(`planning.condition_limit`, on by default) no plan crosses a singular set, so every motion
of a run stays on the branch it starts on; a pose whose only collision-free solutions lie on
another branch is out of reach for that run, and the check says so rather than pass a cell
that the run then fails (9 tasks of 50 random cells did, before this rule).
"""

from __future__ import annotations

import numpy as np

from takeapart.grasping import FINGER_STANDOFF_M, top_down_grasp
from takeapart.planning.condition_limit import on_branch
from takeapart.planning.scene import PlanningScene
from takeapart.world.cell import Cell, CellRobot
from takeapart.world.transforms import pose

# the loop's approach geometry (takeapart.loop; a test keeps the two equal): importing the
# loop here would load the planners for a command that plans nothing
APPROACH_M = 0.10  # pre-grasp (and the pose above a slot) above the grasp
GRASP_CLEARANCE_M = 0.015  # the held part's bottom above its support at the set-down
SET_DOWN_CLEAR_M = 0.01  # the monitor's contact margin: nearer, it stops the set-down


def _q_ref(r: CellRobot) -> np.ndarray:
    return r.observation if r.observation is not None else r.home


OFF_BRANCH = (
    "no IK on the working branch (the observation pose's; reaching another crosses a "
    "singular configuration, above the run's condition-number limit)"
)


def working_branch_solutions(robot: CellRobot, T: np.ndarray) -> list[np.ndarray]:
    """The IK solutions of TCP pose `T` on the robot's working branch (the module
    docstring), nearest its observation pose first."""
    return on_branch(robot, robot.ik.solve_sorted(T, _q_ref(robot)), _q_ref(robot))


def _scene_at_observation(cell: Cell, robot: str) -> PlanningScene:
    scene = PlanningScene(cell, robot)
    for other in cell.robots:
        if other.name != robot:
            scene.set_joint_state(other.name, _q_ref(other))
    return scene


def grasp_poses(robot: CellRobot, T_world_part: np.ndarray, size: np.ndarray):
    """The loop's grasp and pre-grasp TCP poses for `robot`'s tool on a part."""
    T_grasp = top_down_grasp(T_world_part, size)
    if robot.tool.grasp == "fingers":
        T_grasp[2, 3] += FINGER_STANDOFF_M
    T_pre = T_grasp.copy()
    T_pre[2, 3] += APPROACH_M
    return T_grasp, T_pre


def _reach(
    robot: CellRobot,
    scene: PlanningScene | None,
    poses: dict[str, np.ndarray],
    clear_m: float = 0.0,
) -> str | None:
    """None when every pose (in order) has IK and, with a scene, is more than `clear_m` from
    collision there; else the reason. The first pose may take any IK solution on the
    working branch (the loop's goal policies take a valid one; joints with a range over 2 pi
    give several), the nearest first; each later one the IK nearest the previous (a straight
    motion follows its branch). The reason given is the nearest solution's."""
    items = list(poses.items())
    what0, T0 = items[0]
    every = robot.ik.solve_sorted(T0, _q_ref(robot))
    if len(every) == 0:
        return f"{what0}: no IK"
    firsts = on_branch(robot, every, _q_ref(robot))
    if not firsts:
        return f"{what0}: {OFF_BRANCH}"
    if scene is None:
        firsts = firsts[:1]
    first_reason = None
    for q in firsts:
        reason = _clear(scene, q, what0, clear_m)
        for what, T in items[1:]:
            if reason is not None:
                break
            q = robot.ik.solve_nearest(T, q)
            reason = f"{what}: no IK" if q is None else _clear(scene, q, what, clear_m)
        if reason is None:
            return None
        first_reason = first_reason or reason
    return first_reason


def _clear(scene: PlanningScene | None, q: np.ndarray, what: str, clear_m: float) -> str | None:
    if scene is None:
        return None
    d = scene.distances(q)
    if d.d_total > clear_m:
        return None
    n = d.nearest
    near = "touches" if d.d_total <= 0 else f"{d.d_total:.3f} m from"
    return f"{what}: {n.a} {near} {n.b}" if n is not None else f"{what}: contact"


def _slot_part(slot, height: float, turn: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The pose and size of a part of `height` resting in `slot` at its yaw + `turn`."""
    T_part = pose(slot.center + np.array([0.0, 0.0, height / 2]), (0.0, 0.0, slot.yaw + turn))
    return T_part, np.array([slot.footprint[0], slot.footprint[1], height])


def set_down_poses(
    robot: CellRobot, slot, height: float, turn: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """TCP at a slot's set-down (the part resting on it, the tool on the part's top, top-down,
    the slot's yaw + `turn`) and APPROACH_M above it."""
    T_grasp, T_above = grasp_poses(robot, *_slot_part(slot, height, turn))
    T_grasp[2, 3] += GRASP_CLEARANCE_M
    T_above[2, 3] += GRASP_CLEARANCE_M
    return T_grasp, T_above


def _set_down_dict(robot: CellRobot, slot, height: float, turn: float = 0.0) -> dict:
    T_set, T_above = set_down_poses(robot, slot, height, turn)
    return {"above the slot": T_above, "set-down": T_set}


def sets_down_on_branch(robot: CellRobot, slot, height: float) -> bool:
    """Whether `robot` has IK on its working branch above `slot` and at its set-down (a
    part of `height`), at the slot's yaw or yaw + pi (the loop's allocation and slot
    choice: IK only, the run checks collisions when it plans)."""
    return any(_reach(robot, None, _set_down_dict(robot, slot, height, turn)) is None
               for turn in (0.0, np.pi))  # fmt: skip


def _holding(scene: PlanningScene, robot: CellRobot, slot, height: float) -> PlanningScene:
    """`scene` with the slot's part (its footprint, `height`) in `robot`'s tool, held as the
    loop holds it: where the grasp put it, `GRASP_CLEARANCE_M` over its support (the same in
    the tool at either of the two set-down yaws)."""
    T_part, size = _slot_part(slot, height)
    T_grasp, _ = grasp_poses(robot, T_part, size)
    scene.attach("slot part", size, np.linalg.solve(T_grasp, T_part))
    return scene


def slot_reachable(
    cell: Cell, robot: CellRobot, slot, height: float, scenes: dict[str, PlanningScene]
) -> str | None:
    """None when `robot` sets a part of `height` down in `slot` (above it, then at it, at the
    slot's yaw or at yaw + pi as the loop may: `place_yaw`) more than `SET_DOWN_CLEAR_M`
    from collision with the part in its tool, the others at observation; else the reason.
    `scenes` caches each robot's scene."""
    no_ik = _reach(robot, None, _set_down_dict(robot, slot, height))
    if no_ik is not None:
        return no_ik
    scene = scenes.get(robot.name)
    if scene is None:
        scene = scenes[robot.name] = _scene_at_observation(cell, robot.name)
    held = _holding(scene, robot, slot, height)
    try:
        reasons = [_reach(robot, held, _set_down_dict(robot, slot, height, turn),
                          SET_DOWN_CLEAR_M) for turn in (0.0, np.pi)]  # fmt: skip
    finally:
        scene.detach()
    return None if None in reasons else reasons[0]
