"""The cell: robots calibrated to one world frame, the static cell, the pack, cameras and
drop-off places, built from a validated cell file (`takeapart.config.schema`).

A `Cell` is the shared description that both the simulated world (`takeapart.world.sim`) and
each robot's planning scene (`takeapart.planning.scene`) are built from. It holds models and
poses, never state that changes during a run (joint states, grasps and component poses live
in the simulated world and in the planning scenes).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from takeapart.config.schema import CellSpec, load_cell_spec
from takeapart.errors import ConfigError
from takeapart.robots.geometry import ArmGeometry
from takeapart.robots.ik import AnalyticIK
from takeapart.robots.kinematics import RobotKinematics
from takeapart.robots.tools import Tool, tool_by_name, with_camera_housing
from takeapart.robots.ur_params import UR10E, URParameters
from takeapart.runtime.intrinsics import CameraIntrinsics
from takeapart.world.transforms import inverse, look_at_optical, pose


@dataclass(frozen=True)
class Box:
    """An oriented box: `T_world_box` at its centre, full edge lengths `size`."""

    name: str
    T_world_box: np.ndarray
    size: np.ndarray
    color: tuple[float, ...] = (0.6, 0.6, 0.6, 1.0)
    mount_for: tuple[str, ...] = ()  # robots whose base stands on it

    @property
    def center(self) -> np.ndarray:
        return self.T_world_box[:3, 3]


@dataclass(frozen=True)
class Component:
    """A pack component: id (`leaf_cell_1`), class label, pose of its centre, box size."""

    id: str
    label: str
    T_world_part: np.ndarray
    size: np.ndarray
    color: tuple[float, ...]
    enabled: bool = True

    def as_box(self) -> Box:
        return Box(self.id, self.T_world_part, self.size, self.color)


@dataclass(frozen=True)
class EyeInHandCamera:
    name: str
    T_flange_camera: np.ndarray  # optical frame on the flange
    intrinsics: CameraIntrinsics


@dataclass(frozen=True)
class FixedCamera:
    name: str
    T_world_camera: np.ndarray  # optical frame
    intrinsics: CameraIntrinsics
    rate_hz: float


@dataclass(frozen=True)
class Dropoff:
    """A drop-off area on the table: centre (its surface), size (x, y) and the turn of its
    axes about the vertical (`yaw`, world frame)."""

    label: str
    center: np.ndarray
    size: np.ndarray
    yaw: float = 0.0

    def slot(self, index: int, part_size: np.ndarray) -> np.ndarray:
        """Centre of the `index`-th place in the area for a part of `part_size`: a grid row by
        row, then a new layer on top when the area is full. The old formula, kept for its
        callers until they use `takeapart.tasks.placement.plan_slots` (which honours `yaw`
        and never stacks); it ignores `yaw`."""
        part_size = np.asarray(part_size, dtype=float)
        nx = max(1, int(self.size[0] // (part_size[0] + 0.01)))
        ny = max(1, int(self.size[1] // (part_size[1] + 0.01)))
        layer, k = divmod(index, nx * ny)
        iy, ix = divmod(k, nx)
        dx = self.size[0] / nx
        dy = self.size[1] / ny
        x = self.center[0] - self.size[0] / 2 + dx * (ix + 0.5)
        y = self.center[1] - self.size[1] / 2 + dy * (iy + 0.5)
        z = self.center[2] + part_size[2] * (layer + 0.5)
        return np.array([x, y, z])

    def contains_xy(self, p: np.ndarray, margin: float = 0.0) -> bool:
        """Whether the world point `p` lies over the area (its yaw honoured), `margin` beyond
        its edges."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        d = np.asarray(p, float)[:2] - self.center[:2]
        local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
        return bool(np.all(np.abs(local) <= self.size / 2 + margin))


@dataclass
class CellRobot:
    """One arm: its model, tool, placement, home and observation configurations."""

    name: str
    params: URParameters
    tool: Tool  # with the eye-in-hand camera's housing, if any
    T_world_base: np.ndarray
    home: np.ndarray
    camera: EyeInHandCamera | None
    observation_camera_pose: np.ndarray | None
    kinematics: RobotKinematics = field(init=False)
    ik: AnalyticIK = field(init=False)
    geometry: ArmGeometry = field(init=False)
    observation: np.ndarray | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        T_fc = self.camera.T_flange_camera if self.camera else None
        self.kinematics = RobotKinematics(self.params, self.tool, self.T_world_base, T_fc)
        self.ik = AnalyticIK(self.kinematics)
        self.geometry = ArmGeometry(self.params, self.tool)

    @property
    def tool_name(self) -> str:
        return self.tool.name

    def solve_camera_pose(self, T_world_camera: np.ndarray, q_ref: np.ndarray) -> np.ndarray | None:
        """Joint configuration that puts the eye-in-hand camera at `T_world_camera`."""
        if self.camera is None:
            return None
        T_world_flange = T_world_camera @ inverse(self.camera.T_flange_camera)
        T_world_tcp = T_world_flange @ self.tool.T_flange_tcp
        return self.ik.solve_nearest(T_world_tcp, q_ref)


_MODELS = {"ur10e": UR10E}


def _rgba(color) -> tuple[float, ...]:
    c = tuple(float(v) for v in color)
    return c if len(c) == 4 else (*c, 1.0)


def tray_boxes(spec_tray, name: str = "tray", T_world_pack: np.ndarray | None = None) -> list[Box]:
    """The tray as five boxes: floor and four walls (its top is open). The tray's centre is
    in the pack frame `T_world_pack` (identity: the world); the boxes turn with the pack."""
    T_wp = np.eye(4) if T_world_pack is None else np.asarray(T_world_pack, float)
    cx, cy, cz = spec_tray.center
    sx, sy, sz = spec_tray.size
    w, f = spec_tray.wall, spec_tray.floor
    color = _rgba(spec_tray.color)
    h = sz - f
    zc = cz + f + h / 2
    parts = [
        ("floor", (cx, cy, cz + f / 2), (sx, sy, f)),
        ("wall_x-", (cx - sx / 2 + w / 2, cy, zc), (w, sy, h)),
        ("wall_x+", (cx + sx / 2 - w / 2, cy, zc), (w, sy, h)),
        ("wall_y-", (cx, cy - sy / 2 + w / 2, zc), (sx - 2 * w, w, h)),
        ("wall_y+", (cx, cy + sy / 2 - w / 2, zc), (sx - 2 * w, w, h)),
    ]
    return [
        Box(f"{name}_{part}", T_wp @ pose(c), np.array(size, float), color)
        for part, c, size in parts
    ]


# the computed observation pose (a robot with an eye-in-hand camera and no `observation`):
# the camera OBS_HEIGHT_M above the tray's base plane, OBS_OFFSET_M from the pack's centre
# towards the robot's base, looking at the pack's centre; the variants tried in order when
# the first has no IK: (height, offset) pairs, higher and nearer the base
OBS_HEIGHT_M = 1.0
OBS_OFFSET_M = 0.22
OBS_VARIANTS = (
    (1.0, 0.22), (1.1, 0.22), (1.0, 0.32), (1.1, 0.32), (1.2, 0.32),
    (1.2, 0.42), (0.9, 0.22), (0.9, 0.32),
)  # fmt: skip


def auto_observation_pose(
    T_world_base: np.ndarray, pack_center: np.ndarray, height: float, offset: float
) -> np.ndarray:
    """T_world_camera (optical) looking down at `pack_center` from `height` above it, moved
    `offset` horizontally towards the robot's base, image `up` = (pack -> base) x z."""
    c = np.asarray(pack_center, float)
    d = np.asarray(T_world_base, float)[:3, 3] - c
    d[2] = 0.0
    n = np.linalg.norm(d)
    d = d / n if n > 1e-9 else np.array([-1.0, 0.0, 0.0])
    position = c + offset * d + np.array([0.0, 0.0, height])
    up = np.cross(d, [0.0, 0.0, 1.0])
    return look_at_optical(position, c, up)


class Cell:
    """The whole cell, built from a validated `CellSpec`."""

    def __init__(self, spec: CellSpec, source: str = "<built-in cell>"):
        self.spec = spec
        self.source = source
        self.name = spec.name
        self.static = [
            Box(b.name, pose(b.center), np.array(b.size, float), _rgba(b.color), tuple(b.mount_for))
            for b in spec.static
        ]
        pp = spec.pack.pose
        self.T_world_pack = pose(pp.xyz, (0.0, 0.0, pp.yaw))
        self.static += tray_boxes(spec.pack.tray, T_world_pack=self.T_world_pack)
        # the tray's centre (its base plane) in the world: where the cameras look
        self.pack_center = (self.T_world_pack @ np.array([*spec.pack.tray.center, 1.0]))[:3]
        self.all_components = [
            Component(
                c.id,
                c.label,
                self.T_world_pack @ pose(c.center, (0.0, 0.0, c.yaw)),
                np.array(c.size, float),
                _rgba(c.color),
                c.enabled,
            )
            for c in spec.pack.components
        ]
        self.components = [c for c in self.all_components if c.enabled]
        self.robots: list[CellRobot] = []
        for i, r in enumerate(spec.robots):
            cam = None
            tool = tool_by_name(r.tool)
            if r.camera is not None:
                T_fc = pose(r.camera.mount.xyz, r.camera.mount.rpy)
                cam = EyeInHandCamera(
                    r.camera.name, T_fc, CameraIntrinsics.d435(r.camera.width, r.camera.height)
                )
                tool = with_camera_housing(tool, T_fc)
            obs_pose = None
            if r.observation is not None:
                o = r.observation
                pos, at, up = (np.asarray(v, float) for v in (o.camera_position, o.look_at, o.up))
                if o.frame == "pack":
                    R, t = self.T_world_pack[:3, :3], self.T_world_pack[:3, 3]
                    pos, at, up = R @ pos + t, R @ at + t, R @ up
                try:
                    obs_pose = look_at_optical(pos, at, up)
                except ValueError as exc:
                    raise ConfigError(source, f"robots[{i}].observation", str(exc)) from None
            robot = CellRobot(
                name=r.name,
                params=_MODELS[r.model],
                tool=tool,
                T_world_base=pose(r.base.xyz, r.base.rpy),
                home=np.array(r.home, dtype=float),
                camera=cam,
                observation_camera_pose=obs_pose,
            )
            if not robot.kinematics.within_limits(robot.home):
                raise ConfigError(source, f"robots[{i}].home", "outside the joint limits")
            if obs_pose is not None:
                if cam is None:
                    raise ConfigError(
                        source, f"robots[{i}].observation", "needs an eye-in-hand 'camera'"
                    )
                q_obs = robot.solve_camera_pose(obs_pose, robot.home)
                if q_obs is None:
                    raise ConfigError(
                        source,
                        f"robots[{i}].observation",
                        "the camera pose is out of the arm's reach (no IK solution)",
                    )
                robot.observation = q_obs
            elif cam is not None:
                self._auto_observation(robot, i)
            self.robots.append(robot)
        self.cameras = []
        for i, c in enumerate(spec.cameras):
            try:
                T = look_at_optical(c.position, c.look_at, c.up)
            except ValueError as exc:
                raise ConfigError(source, f"cameras[{i}]", str(exc)) from None
            self.cameras.append(
                FixedCamera(c.name, T, CameraIntrinsics.d435(c.width, c.height), c.rate_hz)
            )
        self.dropoffs = {
            d.label: Dropoff(
                d.label, np.array(d.center, float), np.array(d.size, float), float(d.yaw)
            )
            for d in spec.dropoffs
        }

    def _auto_observation(self, robot: CellRobot, i: int) -> None:
        """Compute the observation pose of a robot whose file gives none (`OBS_VARIANTS`)."""
        for height, offset in OBS_VARIANTS:
            T = auto_observation_pose(robot.T_world_base, self.pack_center, height, offset)
            q = robot.solve_camera_pose(T, robot.home)
            if q is not None:
                robot.observation_camera_pose = T
                robot.observation = q
                return
        raise ConfigError(
            self.source,
            f"robots[{i}].observation",
            "none given, and no computed camera pose above the pack (heights 0.9-1.2 m, "
            "0.22-0.42 m towards the base) is in the arm's reach; give one",
        )

    @classmethod
    def load(cls, path: str | Path | None = None) -> Cell:
        spec = load_cell_spec(path)
        return cls(spec, source=str(path) if path is not None else "<built-in cell>")

    def robot(self, name: str) -> CellRobot:
        for r in self.robots:
            if r.name == name:
                return r
        known = ", ".join(r.name for r in self.robots)
        raise KeyError(f"no robot '{name}' in cell '{self.name}' (robots: {known})")

    def dropoff_for(self, p: np.ndarray, margin: float = 0.0) -> Dropoff | None:
        """The drop-off area over which the world point `p` lies, if any."""
        for d in self.dropoffs.values():
            if d.contains_xy(p, margin):
                return d
        return None

    def component(self, cid: str) -> Component:
        for c in self.all_components:
            if c.id == cid:
                return c
        raise KeyError(f"no component '{cid}' in cell '{self.name}'")

    def summary(self) -> dict:
        """The `takeapart cell --json` summary (keys in shared/DESIGN.md)."""
        cams = [
            {"name": r.camera.name, "kind": "eye_in_hand_rgbd", "robot": r.name}
            for r in self.robots
            if r.camera
        ]
        cams += [{"name": c.name, "kind": "eye_to_hand_depth"} for c in self.cameras]
        return {
            "name": self.name,
            "source": self.source,
            "robots": [
                {
                    "name": r.name,
                    "model": r.params.model,
                    "tool": r.tool.name,
                    "base_xyz": r.T_world_base[:3, 3].round(4).tolist(),
                    "home": r.home.round(4).tolist(),
                    "observation": None
                    if r.observation is None
                    else r.observation.round(4).tolist(),
                }
                for r in self.robots
            ],
            "cameras": cams,
            "components": [
                {
                    "id": c.id,
                    "label": c.label,
                    "enabled": c.enabled,
                    "center": c.T_world_part[:3, 3].round(4).tolist(),
                    "size": c.size.round(4).tolist(),
                }
                for c in self.all_components
            ],
            "dropoffs": {k: v.center.round(4).tolist() for k, v in self.dropoffs.items()},
            "dropoff_areas": [
                {
                    "label": d.label,
                    "center": d.center.round(4).tolist(),
                    "size": d.size.round(4).tolist(),
                    "yaw": round(d.yaw, 4),
                }
                for d in self.dropoffs.values()
            ],
            "pack_pose": {
                "xyz": self.T_world_pack[:3, 3].round(4).tolist(),
                "yaw": round(float(self.spec.pack.pose.yaw), 4),
            },
            "static": [b.name for b in self.static],
        }
