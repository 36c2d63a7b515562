"""One randomised view of the simulated cell per image: placements, partial disassembly,
colours, lighting, an eye-in-hand camera pose the arm really reaches, and the exact labels
from the renderer's segmentation (`takeapart.perception.dataset` for the method).
"""

from __future__ import annotations

import colorsys
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from takeapart.perception.camera import look_at_optical
from takeapart.perception.dataset_records import (
    CLASS_ID,
    DISTRACTOR_SIZES,
    PARKED_Z,
    DatasetConfig,
    InstanceLabel,
    Sample,
)
from takeapart.perception.polygons import mask_to_polygon


def set_body_color(sim, name: str, rgba: Sequence[float]) -> None:
    """Recolour a single-link body of a `SimulatedCell` (uses its internals: the body uid and
    the PyBullet client; a candidate for a public `SimulatedCell.set_color`)."""
    import pybullet as pb

    pb.changeVisualShape(
        sim._bodies[name], -1, rgbaColor=[float(c) for c in rgba], physicsClientId=sim.client
    )


def _yaw_pose(x: float, y: float, z: float, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = (x, y, z)
    return T


def _footprint(T: np.ndarray, size: np.ndarray, margin: float = 0.003) -> np.ndarray:
    """The (4,2) corners of a box's footprint on the xy plane."""
    h = np.asarray(size[:2], dtype=float) / 2.0 + margin
    corners = np.array([[-h[0], -h[1]], [h[0], -h[1]], [h[0], h[1]], [-h[0], h[1]]])
    return corners @ T[:2, :2].T + T[:2, 3]


def _overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test of two convex quadrilaterals (4,2)."""
    for poly in (a, b):
        for i in range(4):
            e = poly[(i + 1) % 4] - poly[i]
            n = np.array([-e[1], e[0]])
            pa, pb_ = a @ n, b @ n
            if pa.max() < pb_.min() or pb_.max() < pa.min():
                return False
    return True


def _jitter_color(rng: np.random.Generator, rgba: Sequence[float], p_random: float) -> tuple:
    r, g, b = (float(c) for c in rgba[:3])
    if rng.random() < p_random:
        h, s, v = rng.random(), rng.uniform(0.2, 0.9), rng.uniform(0.3, 0.95)
    else:
        h, s, v = colorsys.rgb_to_hsv(r, g, b)
        h = (h + rng.uniform(-0.04, 0.04)) % 1.0
        s = float(np.clip(s * rng.uniform(0.7, 1.3), 0.0, 1.0))
        v = float(np.clip(v * rng.uniform(0.7, 1.25), 0.05, 1.0))
    return (*colorsys.hsv_to_rgb(h, s, v), 1.0)


@dataclass
class SceneRandomizer:
    """Owns one `SimulatedCell` with every component (screws included) and draws samples.

    ``sample(seed, index)`` sets every pose, colour and joint of the scene from
    ``default_rng([seed, index])`` before rendering, so a sample depends on nothing else.
    """

    config: DatasetConfig = field(default_factory=DatasetConfig)
    cell: object | None = None

    def __post_init__(self) -> None:
        from takeapart.world.cell import Box, Cell, tray_boxes
        from takeapart.world.sim import SimulatedCell

        if self.cell is None:
            self.cell = Cell.load()
        self.sim = SimulatedCell(self.cell)
        for comp in self.cell.all_components:
            if not comp.enabled:  # screws: switched off in the cell file, needed here
                self.sim.add_obstacle(comp.as_box())
        self.components = {c.id: c for c in self.cell.all_components if c.label in CLASS_ID}
        self._static_colors = {b.name: b.color for b in self.cell.static}
        tray = self.cell.spec.pack.tray
        inner = np.array(tray.size[:2]) / 2.0 - tray.wall
        # the tray's inside in the pack frame; footprints are tested there (`_in_tray`)
        self._tray_lo = np.array(tray.center[:2]) - inner
        self._tray_hi = np.array(tray.center[:2]) + inner
        self._T_pack = np.asarray(self.cell.T_world_pack, float)
        # the tray's boxes as the cell places them: moved with the pack when it is turned
        boxes = tray_boxes(self.cell.spec.pack.tray, T_world_pack=self._T_pack)
        self._tray = [(b.name, np.asarray(b.T_world_box, float)) for b in boxes]
        self._tray_half = np.asarray(self.cell.spec.pack.tray.size[:2], float) / 2.0
        # unlabelled boxes, made only when drawn (0: the scene has exactly the cell's bodies)
        self._distractors: list[tuple[str, np.ndarray]] = []
        if self.config.max_distractors > 0:
            park = np.eye(4)
            park[:3, 3] = (0.0, 0.0, PARKED_Z)
            for k, size in enumerate(DISTRACTOR_SIZES):
                name, size = f"distractor_{k}", np.asarray(size, float)
                self.sim.add_obstacle(Box(name, park.copy(), size))
                self._distractors.append((name, size))
        # which leaf cell holds each screw down (the one whose footprint contains it)
        self._host: dict[str, str] = {}
        cells = [c for c in self.components.values() if c.label == "leaf_cell"]
        for c in self.components.values():
            if c.label != "screw":
                continue
            for lc in cells:
                local = np.linalg.solve(lc.T_world_part, np.append(c.T_world_part[:3, 3], 1.0))
                if np.all(np.abs(local[:2]) <= lc.size[:2] / 2.0):
                    self._host[c.id] = lc.id
                    break

    def close(self) -> None:
        self.sim.close()

    def __enter__(self) -> SceneRandomizer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- drawing the scene --------------------------------------------------------------------
    def _pack_motion(self, seed: int, index: int) -> np.ndarray | None:
        """The world motion D of the whole pack for one image (None: the cell's own pose):
        a turn about the tray's centre by a yaw from +-pack_yaw_deg, then a shift of up to
        +-pack_shift_m in x and y. Drawn from its own stream, so that every other draw of
        the image is what it is on the cell's own pose."""
        cfg = self.config
        if not cfg.turns_pack:
            return None
        rng = np.random.default_rng([int(seed), int(index), 1])
        yaw = rng.uniform(-math.radians(cfg.pack_yaw_deg), math.radians(cfg.pack_yaw_deg))
        shift = rng.uniform(-cfg.pack_shift_m, cfg.pack_shift_m, 2)
        cx, cy = np.asarray(self.cell.pack_center, float)[:2]
        back = np.eye(4)
        back[:2, 3] = (-cx, -cy)
        return _yaw_pose(cx + shift[0], cy + shift[1], 0.0, yaw) @ back

    def _place_distractors(
        self, seed: int, index: int, T_world_pack: np.ndarray, prints: list[np.ndarray]
    ) -> None:
        """Up to `max_distractors` of the unlabelled boxes, on the table in and around the
        tray (pack frame: within its half-size plus 0.15 m), any yaw, random colours, off the
        footprints `prints` of the parts in the scene; the others parked. Drawn from their
        own stream, as the pack's turn is."""
        if not self._distractors:
            return
        rng = np.random.default_rng([int(seed), int(index), 2])
        n = int(rng.integers(0, self.config.max_distractors + 1))
        chosen = set(rng.choice(len(self._distractors), size=n, replace=False).tolist())
        base_z = float(np.asarray(self.cell.pack_center, float)[2])
        reach = self._tray_half + 0.15
        centre = np.asarray(self.cell.spec.pack.tray.center[:2], float)
        for k, (name, size) in enumerate(self._distractors):
            T = np.eye(4)
            T[:3, 3] = (0.0, 0.0, PARKED_Z)
            if k in chosen:
                for _ in range(12):
                    x, y = centre + rng.uniform(-reach, reach)
                    local = _yaw_pose(x, y, 0.0, rng.uniform(-math.pi, math.pi))
                    cand = T_world_pack @ local
                    in_tray = bool(np.all(np.abs([x, y] - centre) <= self._tray_half))
                    floor = self.cell.spec.pack.tray.floor if in_tray else 0.0
                    cand[2, 3] = base_z + floor + size[2] / 2.0  # on the tray's floor or table
                    fp = _footprint(cand, size)
                    if not any(_overlap(fp, q) for q in prints):
                        T = cand
                        prints.append(fp)
                        break
            self.sim.set_body_pose(name, T)
            set_body_color(self.sim, name, _jitter_color(rng, (0.5, 0.5, 0.5, 1.0), 1.0))

    def _place(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """Jittered poses of the main components (no screws), footprints kept apart and
        inside the tray."""
        poses: dict[str, np.ndarray] = {}
        prints: dict[str, np.ndarray] = {}
        order = [c for c in self.components.values() if c.label == "leaf_cell"]
        order += [c for c in self.components.values() if c.label not in ("leaf_cell", "screw")]
        for comp in order:
            T0 = comp.T_world_part
            yaw0 = math.atan2(T0[1, 0], T0[0, 0])
            small = comp.label == "leaf_cell"
            dxy, dyaw = (0.012, math.radians(3.0)) if small else (0.05, math.radians(25.0))
            chosen = T0
            for _ in range(12):
                x, y = T0[:2, 3] + rng.uniform(-dxy, dxy, 2)
                T = _yaw_pose(x, y, T0[2, 3], yaw0 + rng.uniform(-dyaw, dyaw))
                fp = _footprint(T, comp.size)
                inside = self._in_tray(fp)
                if inside and not any(_overlap(fp, q) for q in prints.values()):
                    chosen = T
                    break
            poses[comp.id] = chosen
            prints[comp.id] = _footprint(chosen, comp.size)
        return poses

    def _in_tray(self, fp: np.ndarray) -> bool:
        """Whether world footprint corners (N, 2) all lie inside the tray (pack frame)."""
        local = (np.asarray(fp, float) - self._T_pack[:2, 3]) @ self._T_pack[:2, :2]
        return bool(np.all(local >= self._tray_lo) and np.all(local <= self._tray_hi))

    def _look(self, robot) -> tuple[np.ndarray, np.ndarray]:
        """The world look-at point and image `up` of `robot`'s observation pose: as the file
        gives them (turned by the pack pose for `frame: pack`), else the computed pose's
        (looking at the pack centre)."""
        o = self.cell.spec.robots[[r.name for r in self.cell.robots].index(robot.name)]
        if o.observation is None:
            return np.array(self.cell.pack_center, float), -robot.observation_camera_pose[:3, 1]
        at = np.array(o.observation.look_at, dtype=float)
        up = np.array(o.observation.up, dtype=float)
        if o.observation.frame == "pack":
            R = self._T_pack[:3, :3]
            at, up = R @ at + self._T_pack[:3, 3], R @ up
        return at, up

    def _camera_pose(
        self, rng: np.random.Generator, robot, motion: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """A camera pose around `robot`'s observation pose that its arm reaches, and the
        joint configuration; raises RuntimeError after many unreachable draws. With the pack
        moved by `motion`, the camera looks where the moved pack is, from where it stands
        (the image's up is the observation pose's: the robot does not know the turn)."""
        T_obs = robot.observation_camera_pose
        target0, up0 = self._look(robot)
        if motion is not None:
            target0 = motion[:3, :3] @ target0 + motion[:3, 3]
        for _ in range(50):
            eye = T_obs[:3, 3] + np.array(
                [rng.uniform(-0.12, 0.12), rng.uniform(-0.12, 0.12), rng.uniform(-0.30, 0.10)]
            )
            target = target0 + np.array([rng.uniform(-0.15, 0.15), rng.uniform(-0.1, 0.1), 0])
            T = look_at_optical(eye, target, up0)
            roll = rng.uniform(-math.radians(20.0), math.radians(20.0))
            c, s = math.cos(roll), math.sin(roll)
            Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            T[:3, :3] = T[:3, :3] @ Rz
            q = robot.solve_camera_pose(T, robot.observation)
            if q is not None and robot.kinematics.within_limits(q):
                return T, q
        raise RuntimeError(f"no reachable camera pose around {robot.name}'s observation pose")

    def sample(self, seed: int, index: int) -> Sample:
        cfg = self.config
        rng = np.random.default_rng([int(seed), int(index)])
        sim = self.sim
        robots = self.cell.robots
        robot = robots[int(rng.integers(len(robots)))]
        # disassembly state
        comps = self.components
        main = [c for c in comps.values() if c.label != "screw"]
        if rng.random() < cfg.p_complete:
            present = {c.id for c in main}
        else:
            p_remove = rng.uniform(0.1, 0.6)
            present = {c.id for c in main if rng.random() >= p_remove}
        screws_on = rng.random() < cfg.p_screws
        poses = self._place(rng)
        for cid, host in self._host.items():
            # screws ride on their leaf cell: same rigid motion as the host
            if screws_on and host in present and rng.random() < 0.8:
                present.add(cid)
            h0 = comps[host].T_world_part
            poses[cid] = poses[host] @ np.linalg.inv(h0) @ comps[cid].T_world_part
        motion = self._pack_motion(seed, index)
        T_world_pack = self._T_pack if motion is None else motion @ self._T_pack
        if motion is not None:
            poses = {cid: motion @ T for cid, T in poses.items()}
            for name, T in self._tray:
                sim.set_body_pose(name, motion @ T)
        for cid, comp in comps.items():
            if cid in present:
                sim.set_body_pose(cid, poses[cid])
            else:
                park = np.eye(4)
                park[:3, 3] = (0.0, 0.0, PARKED_Z)
                sim.set_body_pose(cid, park)
            set_body_color(sim, cid, _jitter_color(rng, comp.color, 0.12))
        prints = [_footprint(poses[c], comps[c].size) for c in sorted(present)]
        self._place_distractors(seed, index, T_world_pack, prints)
        for name, rgba in self._static_colors.items():
            set_body_color(sim, name, _jitter_color(rng, rgba, 0.05))
        # arms: the imaging arm at an IK solution, the other at its observation pose or home
        T_cam, q = self._camera_pose(rng, robot, motion)
        sim.set_joint_positions(robot.name, q)
        for other in robots:
            if other.name == robot.name:
                continue
            q_other = other.observation if rng.random() < 0.5 else other.home
            if q_other is None:
                q_other = other.home
            sim.set_joint_positions(other.name, q_other)
        # lighting
        az = rng.uniform(0.0, 2.0 * math.pi)
        el = rng.uniform(math.radians(25.0), math.radians(90.0))
        light = (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))
        shadow = bool(rng.random() < 0.7)
        K = robot.camera.intrinsics.scaled(cfg.width, cfg.height)
        frame = sim.render(
            sim.robot_camera_pose(robot.name),
            K,
            robot.camera.name,
            light_direction=light,
            shadow=shadow,
        )
        gain = rng.uniform(0.75, 1.2)
        noise = rng.uniform(0.0, 4.0)
        rgb = frame.rgb.astype(np.float64) * gain + rng.normal(0.0, noise, frame.rgb.shape)
        frame = type(frame)(
            frame.camera,
            np.clip(np.rint(rgb), 0, 255).astype(np.uint8),
            frame.depth,
            frame.segmentation,
            frame.labels,
            frame.T_world_camera,
            frame.intrinsics,
        )
        instances, masks = self._labels(frame, poses, present)
        return Sample(
            index=int(index),
            robot=robot.name,
            frame=frame,
            instances=instances,
            masks=masks,
            present=tuple(sorted(present)),
            light_direction=light,
            shadow=shadow,
            T_world_pack=T_world_pack.copy(),
        )

    def _labels(
        self, frame, poses: dict[str, np.ndarray], present: set[str]
    ) -> tuple[list[InstanceLabel], np.ndarray]:
        cfg = self.config
        H, W = frame.segmentation.shape
        masks = np.zeros((H, W), dtype=np.uint8)
        out: list[InstanceLabel] = []
        counts = np.bincount(frame.segmentation.ravel() + 1, minlength=len(frame.labels) + 1)
        for idx, name in enumerate(frame.labels):
            if name not in self.components or name not in present:
                continue
            if counts[idx + 1] < cfg.min_instance_px:
                continue
            m = frame.segmentation == idx
            poly = mask_to_polygon(m, cfg.min_fragment_px, cfg.polygon_tolerance_px)
            if poly is None or len(poly) < 3:
                continue
            comp = self.components[name]
            norm = np.clip(poly / np.array([W, H], dtype=float), 0.0, 1.0)
            out.append(
                InstanceLabel(
                    body=name,
                    label=comp.label,
                    class_id=CLASS_ID[comp.label],
                    polygon=norm,
                    area_px=int(counts[idx + 1]),
                    T_world_obj=poses[name].copy(),
                    size=tuple(float(s) for s in comp.size),
                )
            )
            masks[m] = len(out)
        return out, masks


# -- writing and reading --------------------------------------------------------------------
