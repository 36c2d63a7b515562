"""The shared workspace map: the fixed depth camera's frames in a 0.03 m OctoMap, with every
robot (and what it holds) filtered out, and the distance field the planners and monitors read.

MoveIt's occupancy-map updater keeps the robot out of its own map with a self filter; here the
filter covers every robot of the cell, since each planning scene already holds the others as
replicas driven by their joint states (paper Fig. 3), and the static cell (table, pedestals,
tray), which the scenes hold exactly as boxes: voxels would only thicken them by up to a voxel.
What stays in the map is what only the camera knows: the pack's components, parts set down,
and anything that moves through the cell.

Inputs are plain data (a depth image, its intrinsics and pose; joint states), never the
simulator: the same code runs on a real camera's frames.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from takeapart.perception.camera import Box as CamBox
from takeapart.perception.camera import CameraIntrinsics
from takeapart.perception.distance_field import DistanceField
from takeapart.perception.occupancy import ExcludedBodies, IntegrationStats, OccupancyMap
from takeapart.world.cell import Cell

# The shared working volume (world): the table and the space above it where both arms work
# (obstacles beyond it are not mapped). 0.03 m cells and a 0.3 m saturation keep a rebuild at
# tens of milliseconds; the field then errs on the safe side by at most sqrt(3) * 0.03 m.
DEFAULT_BOUNDS = ((-1.05, -0.9, -0.06), (1.05, 0.9, 1.44))


class WorkspaceMap:
    """Occupancy map + conservative distance field of the shared workspace."""

    def __init__(
        self,
        cell: Cell,
        resolution: float = 0.03,
        field_cell: float = 0.03,
        bounds=DEFAULT_BOUNDS,
        robot_padding: float = 0.04,
        static_padding: float = 0.02,
        max_distance: float = 0.3,
        prune_filter: bool = True,
        reuse_rays: bool = True,
    ):
        self.cell = cell
        self.resolution = resolution
        self.map = OccupancyMap(
            resolution=resolution,
            max_range=3.0,
            bounds=bounds,
            prune_filter=prune_filter,
            reuse_rays=reuse_rays,
        )
        self.field = DistanceField(
            bounds, voxel_size=resolution, cell_size=field_cell, max_distance=max_distance
        )
        self.robot_padding = robot_padding
        # paddings are folded into the sizes (one ExcludedBodies has a single padding)
        self._static_T = np.array([b.T_world_box for b in cell.static]).reshape(-1, 4, 4)
        self._static_h = np.array([0.5 * b.size + static_padding for b in cell.static])
        self.static_padding = static_padding
        self._known_T = np.zeros((0, 4, 4))
        self._known_h = np.zeros((0, 3))
        self.version = 0  # bumped by every change of the map (a frame, the known objects)

    def set_known_objects(self, boxes) -> None:
        """Objects the planning scenes hold as boxes (components perception has localised, as
        MoveIt adds detected objects to its planning scene): filtered out of the map like the
        static cell, so the map keeps only what nobody knows about."""
        self._known_T = np.array([b.T_world_box for b in boxes]).reshape(-1, 4, 4)
        self._known_h = np.array([0.5 * np.asarray(b.size) + self.static_padding for b in boxes])
        self._known_h = self._known_h.reshape(-1, 3)
        self.version += 1
        # voxels seen on them before are forgotten (the next frame rebuilds the map without
        # them: rays ending on a filtered surface never clear the voxel of that surface)
        self.map.clear()

    def exclusions(
        self,
        joint_states: Mapping[str, np.ndarray],
        held: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
    ) -> ExcludedBodies:
        """The robots' capsules at `joint_states` and the boxes they hold (robot -> (size,
        T_tcp_part)), padded, plus the static cell."""
        a, b, r = [], [], []
        boxes_T, boxes_h = [], []
        for robot in self.cell.robots:
            q = joint_states.get(robot.name)
            if q is None:
                continue
            poses = robot.kinematics.link_poses(q)
            ca, cb, cr = robot.geometry.capsules_world(poses)
            a.append(ca)
            b.append(cb)
            r.append(cr)
            if held and robot.name in held:
                size, T_tcp_part = held[robot.name]
                T_tcp = poses[7] @ robot.tool.T_flange_tcp
                boxes_T.append(T_tcp @ np.asarray(T_tcp_part, float))
                boxes_h.append(0.5 * np.asarray(size, float) + self.robot_padding)
        return ExcludedBodies(
            capsule_a=np.concatenate(a) if a else np.zeros((0, 3)),
            capsule_b=np.concatenate(b) if b else np.zeros((0, 3)),
            capsule_radius=(np.concatenate(r) + self.robot_padding) if r else np.zeros(0),
            box_T_world_box=np.concatenate(
                [np.array(boxes_T).reshape(-1, 4, 4), self._static_T, self._known_T]
            ),
            box_half_extents=np.concatenate(
                [np.array(boxes_h).reshape(-1, 3), self._static_h, self._known_h]
            ),
            padding=0.0,
        )

    def integrate(
        self,
        depth_m: np.ndarray,
        intrinsics: CameraIntrinsics,
        T_world_camera: np.ndarray,
        joint_states: Mapping[str, np.ndarray],
        held: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
        update_field: bool = True,
    ) -> IntegrationStats:
        """One depth frame into the map (self-filtered, rays cleared), then the field."""
        self.version += 1
        stats = self.map.integrate_depth(
            depth_m,
            intrinsics,
            T_world_camera,
            exclude=self.exclusions(joint_states, held),
            edge_threshold=0.05,
        )
        if update_field:
            self.field.update_from_map(self.map)
        return stats

    def occupied_centers(self) -> np.ndarray:
        return self.map.occupied_centers()

    @property
    def n_occupied(self) -> int:
        return self.map.n_occupied


def static_boxes_as_camera_boxes(cell: Cell) -> list[CamBox]:
    """The static cell as `perception.camera.Box` (for the analytic ray caster and fields)."""
    return [CamBox(b.T_world_box, 0.5 * b.size) for b in cell.static]
