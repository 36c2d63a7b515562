"""The synthetic YOLO-seg data set, rendered from the simulated cell.

Why synthetic, and why like this
--------------------------------
The paper trains YOLOv8-Seg on 226 real photographs of e-NV200 parts (542 after
augmentation). Here the cell is simulated, so the images come from the same renderer the
perception stack sees at run time (PyBullet's TINY renderer) and the labels are exact: one
instance per component body, its polygon traced from the renderer's segmentation.

Each image is one eye-in-hand view "at and around" a robot's observation pose:

* camera pose: the robot's observation camera pose, moved by up to +-0.12 m sideways and
  -0.30..+0.10 m in height, aimed at a point jittered inside the tray and rolled by up to
  +-20 degrees about the optical axis. The pose is then **solved by IK and the arm put there**
  (`CellRobot.solve_camera_pose`), and the image rendered from the camera pose the arm really
  reaches: every image is one the robot could take, its own tool and the other arm occlude
  the scene as they would, and unreachable poses are re-drawn rather than rendered;
* lighting: a random light direction over the upper hemisphere, shadows on or off, then a
  global gain and sensor noise on the RGB image (the TINY renderer has no other light model);
* colours: each component's colour jittered in HSV around its cell-file colour, now and then
  a random one (so the network cannot rely on colour alone), the tray and table jittered too;
* placements: every component moved in x, y and yaw within the tray (small moves for the leaf
  cells that fill it, larger ones for busbar, cable and service plug, re-drawn if footprints
  overlap); screws move with the leaf cell that they hold down;
* partial disassembly: a random subset of components removed (parked out of sight, which for
  the renderer is the same as removed and keeps one simulator for the whole run); screws are
  switched on in about half the images, only on leaf cells still present.

The classes are the paper's four (cable, busbar, leaf_cell, service_plug) plus screw.

Split: 80 / 10 / 10 % (train / val / test) of a seeded permutation. The paper's 474/45/23
(87 / 8 / 4 %) leaves too few test images for a stable mAP; synthetic images are cheap, so
the test split gets as many as validation. Images are independent draws (no augmented copies
of one another), so no near-duplicate crosses the split.

Determinism: image ``i`` is drawn from ``numpy.random.default_rng([seed, i])`` and every body
pose, colour and joint state is set for every image, so the same seed gives the same data set
whatever the number of worker processes.

Layout (what ultralytics reads, plus what the 3-D evaluation needs)::

    DIR/data.yaml                      ultralytics data file (absolute path, names)
    DIR/dataset.json                   count, seed, split sizes, instances per class
    DIR/images/<split>/<stem>.png      RGB
    DIR/labels/<split>/<stem>.txt      YOLO-seg: "class x1 y1 x2 y2 ..." normalised to [0, 1]
    DIR/depth/<split>/<stem>.png       16-bit depth in 0.1 mm (0 = no return)
    DIR/masks/<split>/<stem>.png       8-bit instance index + 1 into the meta instances
    DIR/meta/<split>/<stem>.json       camera pose, intrinsics, instances (ground-truth pose)

Polygon coordinates are continuous image coordinates with the origin at the top-left
*corner* of the image (pixel (u, v) covers [u, u+1] x [v, v+1]), divided by width and height,
which is how ultralytics rasterises them.
"""

from __future__ import annotations

import colorsys
import io
import json
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image

from takeapart.errors import UserError
from takeapart.fileio import atomic_write_bytes, atomic_write_json, atomic_write_text
from takeapart.perception.camera import CameraIntrinsics, look_at_optical

__all__ = [
    "CLASSES",
    "CLASS_ID",
    "DatasetConfig",
    "InstanceLabel",
    "Sample",
    "SceneRandomizer",
    "mask_to_polygon",
    "rasterize_polygon",
    "set_body_color",
    "write_dataset",
    "load_split",
    "GroundTruthImage",
    "decode_depth_png",
    "encode_depth_png",
]

# The paper's four classes, then screws.
CLASSES: tuple[str, ...] = ("cable", "busbar", "leaf_cell", "service_plug", "screw")
CLASS_ID: dict[str, int] = {c: i for i, c in enumerate(CLASSES)}

SPLITS: tuple[str, ...] = ("train", "val", "test")
DEPTH_SCALE = 1e-4  # metres per unit of the 16-bit depth PNG (0.1 mm, up to 6.5 m)
PARKED_Z = -50.0  # where a "removed" body goes: far below the floor, never in view


@dataclass(frozen=True)
class DatasetConfig:
    """What a data set is drawn from. Defaults are the shipped model's data set."""

    count: int = 400
    seed: int = 0
    width: int = 640
    height: int = 480
    split: tuple[float, float, float] = (0.8, 0.1, 0.1)
    min_instance_px: int = 12  # instances with fewer visible pixels get no label
    min_fragment_px: int = 6  # fragments of a mask smaller than this are dropped
    p_screws: float = 0.5  # share of images with screws switched on
    p_complete: float = 0.3  # share of images with the whole pack present
    polygon_tolerance_px: float = 0.7  # Douglas-Peucker tolerance of the label polygons

    def __post_init__(self) -> None:
        if self.count < 1:
            raise UserError(f"dataset: --count {self.count}: expected a positive integer")
        if self.width < 32 or self.height < 32:
            raise UserError(f"dataset: image size {self.width}x{self.height}: expected >= 32")
        if len(self.split) != 3 or abs(sum(self.split) - 1.0) > 1e-9 or min(self.split) < 0:
            raise UserError(f"dataset: split {self.split}: expected three fractions summing to 1")


@dataclass(frozen=True)
class InstanceLabel:
    """One labelled instance in one image."""

    body: str  # component id, e.g. "leaf_cell_2", "screw_5"
    label: str
    class_id: int
    polygon: np.ndarray  # (N, 2) normalised corner-origin coordinates in [0, 1]
    area_px: int  # visible pixels of the mask
    T_world_obj: np.ndarray  # ground-truth pose of the body's centre
    size: tuple[float, float, float]  # ground-truth box size (metres)


@dataclass(frozen=True)
class Sample:
    """One rendered image with its labels and the state it was drawn from."""

    index: int
    robot: str
    frame: object  # takeapart.world.sim.Frame
    instances: list[InstanceLabel]
    masks: np.ndarray  # (H, W) uint8: 0 background, k = instances[k - 1]
    present: tuple[str, ...]  # components in the scene (visible or not)
    light_direction: tuple[float, float, float]
    shadow: bool

    def label_text(self) -> str:
        lines = []
        for inst in self.instances:
            coords = " ".join(f"{v:.6f}" for v in inst.polygon.ravel())
            lines.append(f"{inst.class_id} {coords}")
        return "\n".join(lines) + ("\n" if lines else "")


# -- masks and polygons ---------------------------------------------------------------------


def _rdp_open(pts: np.ndarray, tol: float) -> np.ndarray:
    """Douglas-Peucker on an open polyline (iterative, keeps both end points)."""
    n = len(pts)
    if n < 3:
        return pts
    keep = np.zeros(n, dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        a, b = pts[i], pts[j]
        seg = b - a
        L = float(np.hypot(*seg))
        rel = pts[i + 1 : j] - a
        if L < 1e-12:
            d = np.hypot(rel[:, 0], rel[:, 1])
        else:
            d = np.abs(seg[0] * rel[:, 1] - seg[1] * rel[:, 0]) / L
        k = int(np.argmax(d))
        if d[k] > tol:
            m = i + 1 + k
            keep[m] = True
            stack.append((i, m))
            stack.append((m, j))
    return pts[keep]


def simplify_polygon(poly: np.ndarray, tol: float) -> np.ndarray:
    """Douglas-Peucker on a closed polygon (N,2), split at the vertex farthest from the
    first one so that both halves are open polylines."""
    poly = np.asarray(poly, dtype=float)
    if len(poly) > 1 and np.allclose(poly[0], poly[-1]):
        poly = poly[:-1]
    if len(poly) <= 4 or tol <= 0:
        return poly
    far = int(np.argmax(np.hypot(*(poly - poly[0]).T)))
    a = _rdp_open(poly[: far + 1], tol)
    b = _rdp_open(np.vstack([poly[far:], poly[:1]]), tol)
    out = np.vstack([a, b[1:-1]])
    return out if len(out) >= 3 else poly


def _polygon_area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _outer_contour(fragment: np.ndarray) -> np.ndarray | None:
    """Outer boundary (N,2) (corner-origin x, y) of one connected binary fragment: the 0.5
    iso-line of the mask sampled at pixel centres, i.e. the pixel edges between inside and
    outside pixels (with the corners between diagonal neighbours cut)."""
    import contourpy

    z = np.pad(fragment.astype(np.float64), 1)
    gen = contourpy.contour_generator(
        z=z, line_type=contourpy.LineType.Separate, name="serial", corner_mask=False
    )
    lines = [ln for ln in gen.lines(0.5) if len(ln) >= 4]
    if not lines:
        return None
    best = max(lines, key=lambda ln: abs(_polygon_area(ln)))
    # padded index coordinates -> pixel-centre coordinates -> corner-origin coordinates
    return best - 1.0 + 0.5


def mask_to_polygon(
    mask: np.ndarray, min_fragment_px: int = 6, tolerance_px: float = 0.7
) -> np.ndarray | None:
    """One polygon (N,2), in corner-origin pixel coordinates, for a binary instance mask.

    Each connected fragment (8-connected) of at least ``min_fragment_px`` pixels contributes
    its outer contour; several fragments (an instance cut in two by an occluder) are joined
    into one polygon by zero-width bridges between their nearest vertices, the way
    ultralytics merges multi-part COCO masks, since a YOLO-seg label has one polygon per
    instance. Holes are not represented. Returns None when nothing is left.
    """
    from scipy import ndimage

    m = np.asarray(mask, dtype=bool)
    lab, n = ndimage.label(m, structure=np.ones((3, 3), dtype=bool))
    if n == 0:
        return None
    sizes = np.bincount(lab.ravel(), minlength=n + 1)[1:]
    order = [int(k) + 1 for k in np.argsort(-sizes) if sizes[k] >= min_fragment_px]
    slices = ndimage.find_objects(lab)
    polys = []
    for k in order:
        sl = slices[k - 1]
        frag = lab[sl] == k
        c = _outer_contour(frag)
        if c is None:
            continue
        c = simplify_polygon(c, tolerance_px)
        c = c + np.array([sl[1].start, sl[0].start], dtype=float)
        polys.append(c)
    if not polys:
        return None
    merged = polys[0]
    for p in polys[1:]:
        d = np.hypot(merged[:, None, 0] - p[None, :, 0], merged[:, None, 1] - p[None, :, 1])
        i, j = np.unravel_index(int(np.argmin(d)), d.shape)
        loop = np.vstack([np.roll(p, -j, axis=0), p[j : j + 1]])
        merged = np.vstack([merged[: i + 1], loop, merged[i:]])
    return merged


def rasterize_polygon(poly: np.ndarray, width: int, height: int) -> np.ndarray:
    """Binary (H,W) mask of the pixels whose centres lie inside ``poly`` (N,2), given in
    corner-origin pixel coordinates (even-odd rule, so zero-width bridges add nothing)."""
    from matplotlib.path import Path as MplPath

    poly = np.asarray(poly, dtype=float)
    out = np.zeros((height, width), dtype=bool)
    if len(poly) < 3:
        return out
    x0 = max(int(np.floor(poly[:, 0].min())), 0)
    x1 = min(int(np.ceil(poly[:, 0].max())), width)
    y0 = max(int(np.floor(poly[:, 1].min())), 0)
    y1 = min(int(np.ceil(poly[:, 1].max())), height)
    if x1 <= x0 or y1 <= y0:
        return out
    uu, vv = np.meshgrid(np.arange(x0, x1) + 0.5, np.arange(y0, y1) + 0.5)
    inside = MplPath(poly).contains_points(np.column_stack([uu.ravel(), vv.ravel()]))
    out[y0:y1, x0:x1] = inside.reshape(uu.shape)
    return out


# -- the randomised scene -------------------------------------------------------------------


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
        from takeapart.world.cell import Cell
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
        self._tray_lo = np.array(tray.center[:2]) - inner
        self._tray_hi = np.array(tray.center[:2]) + inner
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
                inside = np.all(fp >= self._tray_lo) and np.all(fp <= self._tray_hi)
                if inside and not any(_overlap(fp, q) for q in prints.values()):
                    chosen = T
                    break
            poses[comp.id] = chosen
            prints[comp.id] = _footprint(chosen, comp.size)
        return poses

    def _camera_pose(self, rng: np.random.Generator, robot) -> tuple[np.ndarray, np.ndarray]:
        """A camera pose around `robot`'s observation pose that its arm reaches, and the
        joint configuration; raises RuntimeError after many unreachable draws."""
        T_obs = robot.observation_camera_pose
        o = self.cell.spec.robots[[r.name for r in self.cell.robots].index(robot.name)]
        target0 = np.array(o.observation.look_at, dtype=float)
        up0 = np.array(o.observation.up, dtype=float)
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
        for cid, comp in comps.items():
            if cid in present:
                sim.set_body_pose(cid, poses[cid])
            else:
                park = np.eye(4)
                park[:3, 3] = (0.0, 0.0, PARKED_Z)
                sim.set_body_pose(cid, park)
            set_body_color(sim, cid, _jitter_color(rng, comp.color, 0.12))
        for name, rgba in self._static_colors.items():
            set_body_color(sim, name, _jitter_color(rng, rgba, 0.05))
        # arms: the imaging arm at an IK solution, the other at its observation pose or home
        T_cam, q = self._camera_pose(rng, robot)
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


def encode_depth_png(depth: np.ndarray) -> bytes:
    """16-bit PNG of a depth image (metres) in units of 0.1 mm; 0 stays 0 (no return)."""
    d = np.asarray(depth, dtype=np.float64)
    d = np.where(np.isfinite(d) & (d > 0), d, 0.0)
    units = np.clip(np.rint(d / DEPTH_SCALE), 0, 65535).astype(np.uint16)
    buf = io.BytesIO()
    Image.fromarray(units).save(buf, format="PNG")
    return buf.getvalue()


def decode_depth_png(path: str | Path) -> np.ndarray:
    """Depth in metres from a PNG written by `encode_depth_png`."""
    with Image.open(path) as im:
        return np.asarray(im, dtype=np.float64) * DEPTH_SCALE


def _png(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(arr).save(buf, format="PNG")
    return buf.getvalue()


def intrinsics_dict(K: CameraIntrinsics) -> dict:
    """The intrinsics as a plain mapping (for JSON side files)."""
    return {
        "width": K.width,
        "height": K.height,
        "fx": K.fx,
        "fy": K.fy,
        "cx": K.cx,
        "cy": K.cy,
        "near": K.near,
        "far": K.far,
    }


def split_assignment(count: int, seed: int, fractions: Sequence[float]) -> list[str]:
    """The split of each image index: a seeded permutation cut at the fractions (the
    validation and test splits get at least one image each when count >= 3)."""
    n_val = int(round(count * fractions[1]))
    n_test = int(round(count * fractions[2]))
    if count >= 3:
        n_val, n_test = max(n_val, 1), max(n_test, 1)
    n_train = max(count - n_val - n_test, 0)
    perm = np.random.default_rng([int(seed), 2**31 - 1]).permutation(count)
    out = [""] * count
    for rank, i in enumerate(perm):
        out[int(i)] = "train" if rank < n_train else "val" if rank < n_train + n_val else "test"
    return out


def write_sample(out: Path, split: str, sample: Sample) -> None:
    stem = f"{sample.index:05d}"
    f = sample.frame
    atomic_write_bytes(out / "images" / split / f"{stem}.png", _png(f.rgb))
    atomic_write_text(out / "labels" / split / f"{stem}.txt", sample.label_text())
    atomic_write_bytes(out / "depth" / split / f"{stem}.png", encode_depth_png(f.depth))
    atomic_write_bytes(out / "masks" / split / f"{stem}.png", _png(sample.masks))
    meta = {
        "index": sample.index,
        "split": split,
        "robot": sample.robot,
        "camera": f.camera,
        "T_world_camera": np.asarray(f.T_world_camera).tolist(),
        "intrinsics": intrinsics_dict(f.intrinsics),
        "light_direction": list(sample.light_direction),
        "shadow": sample.shadow,
        "present": list(sample.present),
        "instances": [
            {
                "body": i.body,
                "label": i.label,
                "class_id": i.class_id,
                "area_px": i.area_px,
                "T_world_obj": i.T_world_obj.tolist(),
                "size": list(i.size),
            }
            for i in sample.instances
        ],
    }
    atomic_write_json(out / "meta" / split / f"{stem}.json", meta)


def write_data_yaml(out: Path) -> Path:
    lines = [
        "# ultralytics data file written by `takeapart detector dataset`",
        f"path: {json.dumps(str(out.resolve()))}",
        "train: images/train",
        "val: images/val",
        "test: images/test",
        "names:",
        *[f"  {i}: {name}" for i, name in enumerate(CLASSES)],
    ]
    return atomic_write_text(out / "data.yaml", "\n".join(lines) + "\n")


def _worker(args: tuple) -> list[dict]:
    out, cfg, indices, splits = args
    rows = []
    with SceneRandomizer(cfg) as scene:
        for i in indices:
            s = scene.sample(cfg.seed, i)
            write_sample(Path(out), splits[i], s)
            rows.append({"index": i, "split": splits[i], "labels": [x.label for x in s.instances]})
    return rows


def write_dataset(
    out: str | Path,
    config: DatasetConfig,
    jobs: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> dict:
    """Render ``config.count`` images into ``out`` (layout in the module docstring) and
    return the summary also written to ``out/dataset.json``."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UserError(f"dataset: --out {out}: exists and is not a folder")
    if out.exists() and any((out / "images").glob("*/*.png")):
        raise UserError(f"dataset: --out {out}: holds a data set already; choose an empty folder")
    splits = split_assignment(config.count, config.seed, config.split)
    rows: list[dict] = []
    if jobs <= 1:
        with SceneRandomizer(config) as scene:
            for i in range(config.count):
                s = scene.sample(config.seed, i)
                write_sample(out, splits[i], s)
                rows.append(
                    {"index": i, "split": splits[i], "labels": [x.label for x in s.instances]}
                )
                if progress is not None:
                    progress(i + 1, config.count)
    else:
        import multiprocessing as mp

        chunks = [list(range(k, config.count, jobs)) for k in range(jobs)]
        with mp.get_context("spawn").Pool(jobs) as pool:
            for part in pool.imap_unordered(
                _worker, [(str(out), config, ch, splits) for ch in chunks]
            ):
                rows.extend(part)
                if progress is not None:
                    progress(len(rows), config.count)
        rows.sort(key=lambda r: r["index"])
    per_split = {s: sum(r["split"] == s for r in rows) for s in SPLITS}
    per_class = {
        s: {c: sum(r["labels"].count(c) for r in rows if r["split"] == s) for c in CLASSES}
        for s in SPLITS
    }
    write_data_yaml(out)
    summary = {
        "out": str(out),
        "data_yaml": str(out / "data.yaml"),
        "count": config.count,
        "seed": config.seed,
        "width": config.width,
        "height": config.height,
        "split_fractions": list(config.split),
        "splits": per_split,
        "instances": per_class,
        "classes": list(CLASSES),
    }
    atomic_write_json(out / "dataset.json", summary)
    return summary


@dataclass(frozen=True)
class GroundTruthImage:
    """One image of a written split, read back for evaluation."""

    stem: str
    image_path: Path
    rgb: np.ndarray
    depth: np.ndarray
    masks: np.ndarray  # (H, W) uint8 instance index + 1
    meta: dict

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return CameraIntrinsics(**self.meta["intrinsics"])

    @property
    def T_world_camera(self) -> np.ndarray:
        return np.asarray(self.meta["T_world_camera"], dtype=float)

    def instance_masks(self) -> list[np.ndarray]:
        return [self.masks == k + 1 for k in range(len(self.meta["instances"]))]


def load_split(root: str | Path, split: str = "test") -> list[GroundTruthImage]:
    """The images of one split of a data set written by `write_dataset`."""
    root = Path(root)
    if root.name == "data.yaml" or root.suffix in (".yaml", ".yml"):
        root = root.parent
    img_dir = root / "images" / split
    if not img_dir.is_dir():
        raise UserError(f"{root}: no '{split}' split (expected {img_dir}/)")
    out = []
    for p in sorted(img_dir.glob("*.png")):
        stem = p.stem
        meta_p = root / "meta" / split / f"{stem}.json"
        if not meta_p.exists():
            raise UserError(f"{meta_p}: missing (the data set was not written by takeapart)")
        with Image.open(p) as im:
            rgb = np.asarray(im.convert("RGB"))
        with Image.open(root / "masks" / split / f"{stem}.png") as im:
            masks = np.asarray(im)
        depth = decode_depth_png(root / "depth" / split / f"{stem}.png")
        out.append(GroundTruthImage(stem, p, rgb, depth, masks, json.loads(meta_p.read_text())))
    return out


def _stderr_progress(done: int, total: int) -> None:
    if done == total or done % 25 == 0:
        print(f"rendered {done}/{total}", file=sys.stderr, flush=True)
