"""The simulated cell: the ground truth (PyBullet, DIRECT mode).

It loads the same URDFs the planner's models come from, the static cell, the pack's
components and any scripted obstacle; it sets joint states, attaches a grasped component to
a tool, moves bodies, renders each camera (RGB, depth in metres, segmentation by body) and
reports real contacts between bodies. Perception observes it and it judges whether a contact
really happened; the planner never reads it.

Each `SimulatedCell` owns its own PyBullet client, so several can run in one process.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from takeapart.world.quiet import quiet_stdout

with quiet_stdout():  # pybullet prints its build time on stdout (C level) when imported
    import pybullet as pb

from takeapart.robots.ur_params import JOINT_NAMES
from takeapart.robots.urdf import (
    MOUNT_LINKS,
    TCP_LINK,
    chain_links,
    disabled_collision_pairs,
    write_urdf,
)
from takeapart.runtime.interfaces import Frame
from takeapart.runtime.intrinsics import CameraIntrinsics
from takeapart.world.cell import Box, Cell
from takeapart.world.transforms import inverse, matrix_from_quaternion_xyzw, quaternion_xyzw


@dataclass(frozen=True)
class Contact:
    """A real contact (or penetration) between two bodies of the simulated world."""

    a: str  # "r1/wrist_3_link", "table", "leaf_cell_1", ...
    b: str
    distance: float  # <= 0
    point_a: tuple[float, float, float]
    point_b: tuple[float, float, float]


class SimulatedCell:
    def __init__(self, cell: Cell):
        self.cell = cell
        self.client = pb.connect(pb.DIRECT)
        self._tmp = tempfile.TemporaryDirectory(prefix="takeapart_sim_")
        self._bodies: dict[str, int] = {}
        self._names: dict[int, str] = {}
        self._robot_uid: dict[str, int] = {}
        self._joint_index: dict[str, list[int]] = {}
        self._link_index: dict[str, dict[str, int]] = {}
        self._q: dict[str, np.ndarray] = {}
        self._attached: dict[str, tuple[str, np.ndarray]] = {}  # part -> (robot, T_tcp_part)
        self._allowed: set[frozenset[str]] = set()
        self._body_kind: dict[str, str] = {}
        self._unknown_attached: set[str] = set()
        self._obstacle_sizes: dict[str, np.ndarray] = {}
        # what each box body was made from, and the last (position, quaternion) handed to
        # PyBullet for it: a mirror of the world (the layered camera) gives the same inputs
        self._boxes: dict[str, Box] = {}
        self._pb_pose: dict[str, tuple[list[float], list[float]]] = {}
        self.urdf_paths: dict[str, Path] = {}
        # bumped whenever anything a camera could see moves, appears or disappears
        self.version = 0
        self._poses_set: dict[str, np.ndarray] = {}  # the last pose given to each body
        self.moved: dict[str, int] = {}  # per body: bumped whenever it moves
        for box in cell.static:
            self._add_box(box, kind="static")
        for comp in cell.components:
            self._add_box(comp.as_box(), kind="component")
        for robot in cell.robots:
            self._add_robot(robot)
            # the base stands on its pedestal: that contact is by design
            for b in cell.static:
                if robot.name in b.mount_for:
                    for link in MOUNT_LINKS:
                        self._allowed.add(frozenset((f"{robot.name}/{link}", b.name)))
        for robot in cell.robots:
            self.set_joint_positions(robot.name, robot.home)

    # -- building ---------------------------------------------------------------------------
    def _add_box(self, box: Box, kind: str, mass: float = 0.0) -> int:
        uid = create_box_body(self.client, box, mass)
        T = box.T_world_box
        self._pb_pose[box.name] = (T[:3, 3].tolist(), quaternion_xyzw(T[:3, :3]).tolist())
        self._boxes[box.name] = box
        self.version += 1
        self._bodies[box.name] = uid
        self._names[uid] = box.name
        self._body_kind[box.name] = kind
        return uid

    def _add_robot(self, robot) -> None:
        T_fc = robot.camera.T_flange_camera if robot.camera else None
        urdf = write_urdf(robot.params, robot.tool, T_flange_camera=T_fc, name=robot.name)
        path = Path(self._tmp.name) / f"{robot.name}.urdf"
        path.write_text(urdf)
        self.urdf_paths[robot.name] = path
        uid = load_robot_body(self.client, path, robot.T_world_base)
        self._robot_uid[robot.name] = uid
        self._bodies[robot.name] = uid
        self._names[uid] = robot.name
        self._body_kind[robot.name] = "robot"
        joints, links = {}, {"base_link": -1}
        for j in range(pb.getNumJoints(uid, physicsClientId=self.client)):
            info = pb.getJointInfo(uid, j, physicsClientId=self.client)
            joints[info[1].decode()] = j
            links[info[12].decode()] = j
        self._joint_index[robot.name] = [joints[n] for n in JOINT_NAMES]
        self._link_index[robot.name] = links

    def close(self) -> None:
        if self.client is not None and pb.isConnected(self.client):
            pb.disconnect(self.client)
        self.client = None
        self._tmp.cleanup()

    def __enter__(self) -> SimulatedCell:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- state ------------------------------------------------------------------------------
    def joint_positions(self, robot: str) -> np.ndarray:
        return self._q[robot].copy()

    def set_joint_positions(self, robot: str, q: np.ndarray) -> None:
        q = np.asarray(q, dtype=float)
        if robot in self._q and np.array_equal(q, self._q[robot]):
            return  # where it stands already (PyBullet holds exactly these values)
        self.version += 1
        self.moved[robot] = self.moved.get(robot, 0) + 1
        uid = self._robot_uid[robot]
        for j, v in zip(self._joint_index[robot], q, strict=True):
            pb.resetJointState(uid, j, float(v), physicsClientId=self.client)
        self._q[robot] = q.copy()
        for part, (r, T_tcp_part) in self._attached.items():
            if r == robot:
                self.set_body_pose(part, self.link_pose(robot, TCP_LINK) @ T_tcp_part)

    def link_pose(self, robot: str, link: str) -> np.ndarray:
        """World pose of a robot link's frame, read from the simulator."""
        uid = self._robot_uid[robot]
        idx = self._link_index[robot][link]
        if idx == -1:
            pos, orn = pb.getBasePositionAndOrientation(uid, physicsClientId=self.client)
        else:
            st = pb.getLinkState(
                uid, idx, computeForwardKinematics=True, physicsClientId=self.client
            )
            pos, orn = st[4], st[5]
        T = np.eye(4)
        T[:3, :3] = matrix_from_quaternion_xyzw(orn)
        T[:3, 3] = pos
        return T

    def body_pose(self, name: str) -> np.ndarray:
        pos, orn = pb.getBasePositionAndOrientation(self._bodies[name], physicsClientId=self.client)
        T = np.eye(4)
        T[:3, :3] = matrix_from_quaternion_xyzw(orn)
        T[:3, 3] = pos
        return T

    def set_body_pose(self, name: str, T: np.ndarray) -> None:
        last = self._poses_set.get(name)
        if last is None or not np.array_equal(last, T):
            self.version += 1
            self.moved[name] = self.moved.get(name, 0) + 1
            self._poses_set[name] = np.array(T, dtype=float)
        pos, orn = np.asarray(T[:3, 3]).tolist(), quaternion_xyzw(T[:3, :3]).tolist()
        self._pb_pose[name] = (pos, orn)
        pb.resetBasePositionAndOrientation(
            self._bodies[name], pos, orn, physicsClientId=self.client
        )

    def add_obstacle(self, box: Box) -> None:
        """A scripted moving body (case study II); move it with `set_body_pose`."""
        if box.name in self._bodies:
            raise ValueError(f"a body named '{box.name}' exists already")
        self._add_box(box, kind="obstacle")
        self._obstacle_sizes[box.name] = np.asarray(box.size, float)

    def remove_body(self, name: str) -> None:
        self.version += 1
        self._poses_set.pop(name, None)
        self._pb_pose.pop(name, None)
        self._boxes.pop(name, None)
        uid = self._bodies.pop(name)
        self._names.pop(uid, None)
        self._body_kind.pop(name, None)
        self._attached.pop(name, None)
        pb.removeBody(uid, physicsClientId=self.client)

    def attach(self, part: str, robot: str, known: bool = True) -> None:
        """Grasp: `part` now moves rigidly with `robot`'s TCP (and may touch its tool).
        `known=False` fixes a body to the tool that the robots' software does not know about
        (case study II's disturbance object): it is left out of `held_parts`, so perception
        has to see it."""
        if part in self._attached:
            raise ValueError(f"'{part}' is attached to {self._attached[part][0]} already")
        T_tcp_part = inverse(self.link_pose(robot, TCP_LINK)) @ self.body_pose(part)
        self._attached[part] = (robot, T_tcp_part)
        if not known:
            self._unknown_attached.add(part)
        self._allowed.add(frozenset((f"{robot}/tool_link", part)))

    def detach(self, part: str, keep_contact: bool = True) -> None:
        """Release: the part stays where it is. The tool still touches it as it lets go; that
        contact stays allowed (`keep_contact`) until `allow_contact(..., allowed=False)`."""
        robot, _ = self._attached.pop(part)
        self._unknown_attached.discard(part)
        if not keep_contact:
            self._allowed.discard(frozenset((f"{robot}/tool_link", part)))

    def support_under(self, part: str) -> tuple[float, float, set[str]]:
        """What a part would fall onto: (its bottom's height, the highest surface under its
        footprint (-inf over nothing), the bodies that surface belongs to), by rays straight
        down from its bottom face, one every centimetre (`support_share`: how much of the
        face that surface bears)."""
        return self._support(part)[:3]

    def support_share(self, part: str) -> float:
        """The share of the part's bottom face (rays one every centimetre) that the highest
        surface under it bears: 1 lying flat on a floor, a few per cent on the edge of a wall
        (where a real part would tip over; the world has no physics for that)."""
        return self._support(part)[3]

    def _support(self, part: str) -> tuple[float, float, set[str], float]:
        T = self.body_pose(part)
        size = next(
            (c.size for c in self.cell.all_components if c.id == part), np.full(3, 0.05)
        )
        h = np.asarray(size, float) / 2
        # a ray every centimetre of the bottom face (a 2 cm cable lies between coarser rays)
        n = [max(2, int(np.ceil(2 * h[i] / 0.01)) + 1) for i in (0, 1)]
        gx, gy = (np.linspace(-h[i], h[i], n[i]) for i in (0, 1))
        xx, yy = np.meshgrid(gx, gy, indexing="ij")
        corners = np.column_stack([xx.ravel(), yy.ravel(), np.full(xx.size, -h[2])])
        starts = corners @ T[:3, :3].T + T[:3, 3]
        bottom = float(starts[:, 2].min())
        starts[:, 2] = bottom - 1e-3
        ends = starts.copy()
        ends[:, 2] = bottom - 3.0
        hits = pb.rayTestBatch(starts.tolist(), ends.tolist(), physicsClientId=self.client)
        own = self._bodies[part]
        hits = [(hit[3][2], hit[0]) for hit in hits if hit[0] >= 0 and hit[0] != own]
        if not hits:
            return bottom, -np.inf, set(), 0.0
        top = max(z for z, _ in hits)
        on_top = [(z, u) for z, u in hits if z > top - 0.005]
        return bottom, top, {self._names[u] for z, u in on_top}, len(on_top) / len(starts)

    def drop_to_support(self, part: str, min_fall: float = 0.0) -> None:
        """Let a free part fall straight down onto the highest surface under its footprint
        (the world has no gravity otherwise: a part let go of stays where it is), when it is
        more than `min_fall` above it."""
        bottom, top, _ = self.support_under(part)
        if not np.isfinite(top) or bottom - top <= min_fall:
            return
        T = self.body_pose(part)
        T[2, 3] -= bottom - top
        self.set_body_pose(part, T)

    def body_kind(self, name: str) -> str:
        """"static", "component", "robot" or "obstacle"."""
        return self._body_kind.get(name, "")

    def attached(self) -> dict[str, str]:
        return {p: r for p, (r, _) in self._attached.items()}

    def held_parts(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """robot -> (size, T_tcp_part) of the component it holds (for self filtering)."""
        sizes = {c.id: c.size for c in self.cell.all_components}
        sizes.update(self._obstacle_sizes)
        return {
            r: (sizes.get(p, np.full(3, 0.05)), T)
            for p, (r, T) in self._attached.items()
            if p not in self._unknown_attached
        }

    def allow_contact(self, a: str, b: str, allowed: bool = True) -> None:
        """Mark a pair (e.g. a tool and the part it is about to grasp) as a contact by design."""
        key = frozenset((a, b))
        if allowed:
            self._allowed.add(key)
        else:
            self._allowed.discard(key)

    # -- cameras ----------------------------------------------------------------------------
    def render(
        self,
        T_world_camera: np.ndarray,
        intrinsics: CameraIntrinsics,
        name: str = "camera",
        light_direction: tuple[float, float, float] = (0.4, -0.6, 1.0),
        shadow: bool = True,
    ) -> Frame:
        T = np.asarray(T_world_camera, dtype=float)
        rgba, zbuf, seg = render_buffers(self.client, T, intrinsics, light_direction, shadow)
        # segmentation: body id in the low 24 bits, link index above (PyBullet's)
        uid = np.where(seg >= 0, seg & ((1 << 24) - 1), -1)
        lut = self.label_lut()
        seg_idx = np.where(uid >= 0, lut[np.clip(uid, 0, len(lut) - 1)], -1).astype(np.int32)
        return self.frame_from_labels(name, T, intrinsics, rgba, zbuf, seg_idx)

    def labels(self) -> tuple[str, ...]:
        """The body names a frame's segmentation indexes (by body id)."""
        return tuple(self._names[u] for u in sorted(self._names))

    def label_lut(self) -> np.ndarray:
        """Body id -> index into `labels()` (-1 for ids no body has)."""
        lut = np.full(max(self._names) + 2, -1, dtype=np.int32)
        for i, u in enumerate(sorted(self._names)):
            lut[u] = i
        return lut

    def frame_from_labels(
        self,
        name: str,
        T: np.ndarray,
        intrinsics: CameraIntrinsics,
        rgba: np.ndarray,
        zbuf: np.ndarray,
        seg_idx: np.ndarray,
    ) -> Frame:
        """A `Frame` from an RGBA image, the GL depth buffer and the segmentation as indices
        into `labels()` (-1: background)."""
        h, w = intrinsics.height, intrinsics.width
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[..., :3].copy()
        zbuf = np.asarray(zbuf, dtype=np.float64).reshape(h, w)
        depth = intrinsics.depth_from_gl_buffer(zbuf)
        seg_idx = np.asarray(seg_idx, dtype=np.int32).reshape(h, w)
        depth[(seg_idx < 0) | (depth >= intrinsics.far)] = 0.0
        return Frame(name, rgb, depth, seg_idx, self.labels(), T.copy(), intrinsics)

    def robot_camera_pose(self, robot: str) -> np.ndarray:
        cam = self.cell.robot(robot).camera
        if cam is None:
            raise ValueError(f"robot '{robot}' has no eye-in-hand camera")
        return self.link_pose(robot, "flange") @ cam.T_flange_camera

    def render_robot_camera(self, robot: str, **kw) -> Frame:
        cam = self.cell.robot(robot).camera
        if cam is None:
            raise ValueError(f"robot '{robot}' has no eye-in-hand camera")
        return self.render(self.robot_camera_pose(robot), cam.intrinsics, cam.name, **kw)

    def render_fixed_camera(self, name: str | None = None, **kw) -> Frame:
        cams = self.cell.cameras
        cam = cams[0] if name is None else next(c for c in cams if c.name == name)
        return self.render(cam.T_world_camera, cam.intrinsics, cam.name, **kw)

    # -- contacts ---------------------------------------------------------------------------
    def _link_name(self, uid: int, link: int) -> str:
        name = self._names[uid]
        if self._body_kind.get(name) != "robot":
            return name
        if link == -1:
            return f"{name}/base_link"
        info = pb.getJointInfo(uid, link, physicsClientId=self.client)
        return f"{name}/{info[12].decode()}"

    def contacts(self, margin: float = 0.0) -> list[Contact]:
        """Every pair of bodies (and robot links) closer than `margin` (0: touching or
        penetrating), including each arm's own non-adjacent links."""
        out: list[Contact] = []
        uids = sorted(self._names)
        for i, ua in enumerate(uids):
            for ub in uids[i + 1 :]:
                ka = self._body_kind[self._names[ua]]
                kb = self._body_kind[self._names[ub]]
                if ka == "static" and kb == "static":
                    continue
                for c in pb.getClosestPoints(ua, ub, margin, physicsClientId=self.client):
                    out.append(self._contact(c))
        # self contacts of each arm, on the pairs its ACM does not disable
        disabled = {frozenset((a, b)) for a, b, _ in disabled_collision_pairs()}
        chain = chain_links()
        for robot, uid in self._robot_uid.items():
            idx = self._link_index[robot]
            for i, la in enumerate(chain):
                for lb in chain[i + 1 :]:
                    if frozenset((la, lb)) in disabled:
                        continue
                    for c in pb.getClosestPoints(
                        uid, uid, margin, idx[la], idx[lb], physicsClientId=self.client
                    ):
                        out.append(self._contact(c))
        return out

    def _contact(self, c) -> Contact:
        return Contact(
            self._link_name(c[1], c[3]),
            self._link_name(c[2], c[4]),
            float(c[8]),
            tuple(c[5]),
            tuple(c[6]),
        )

    def collisions(self, margin: float = 0.0) -> list[Contact]:
        """The contacts that count as collisions: any involving a robot or a carried part,
        except those by design (a base on its pedestal, a tool and the part it holds or is
        allowed to touch)."""
        return self.collisions_among(self.contacts(margin))

    def collisions_among(self, contacts: list[Contact]) -> list[Contact]:
        """Those of `contacts` that count as collisions (see `collisions`)."""
        attached = set(self._attached)
        out = []
        for c in contacts:
            if frozenset((c.a, c.b)) in self._allowed:
                continue
            involved = [c.a, c.b]
            if not any("/" in n or n in attached for n in involved):
                continue
            # a tool touching the part it is allowed to grasp, at the tool link level
            out.append(c)
        return out

    def min_distance_between_robots(self, a: str, b: str, max_distance: float = 2.0) -> float:
        pts = pb.getClosestPoints(
            self._robot_uid[a], self._robot_uid[b], max_distance, physicsClientId=self.client
        )
        return min((float(p[8]) for p in pts), default=max_distance)


# -- bodies and renders on any client (the world's own, or a mirror of it) -----------------
def create_box_body(client: int, box: Box, mass: float = 0.0) -> int:
    half = (np.asarray(box.size) / 2).tolist()
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
    vis = pb.createVisualShape(
        pb.GEOM_BOX, halfExtents=half, rgbaColor=list(box.color), physicsClientId=client
    )
    T = box.T_world_box
    return pb.createMultiBody(
        baseMass=mass,
        baseCollisionShapeIndex=col,
        baseVisualShapeIndex=vis,
        basePosition=T[:3, 3].tolist(),
        baseOrientation=quaternion_xyzw(T[:3, :3]).tolist(),
        physicsClientId=client,
    )


def load_robot_body(client: int, urdf: Path, T_world_base: np.ndarray) -> int:
    T = T_world_base
    return pb.loadURDF(
        str(urdf),
        basePosition=T[:3, 3].tolist(),
        baseOrientation=quaternion_xyzw(T[:3, :3]).tolist(),
        useFixedBase=True,
        physicsClientId=client,
    )


def render_buffers(
    client: int,
    T_world_camera: np.ndarray,
    intrinsics: CameraIntrinsics,
    light_direction: tuple[float, float, float] = (0.4, -0.6, 1.0),
    shadow: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """PyBullet's TinyRenderer image of a client from a camera: (rgba, GL depth buffer,
    segmentation of body id and link index), each (h, w)."""
    T = np.asarray(T_world_camera, dtype=float)
    eye = T[:3, 3]
    target = eye + T[:3, 2]
    up = -T[:3, 1]
    view = pb.computeViewMatrix(eye.tolist(), target.tolist(), up.tolist())
    w, h = intrinsics.width, intrinsics.height
    _, _, rgba, zbuf, seg = pb.getCameraImage(
        w,
        h,
        view,
        intrinsics.projection_matrix_gl_list(),
        renderer=pb.ER_TINY_RENDERER,
        flags=pb.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
        lightDirection=list(light_direction),
        shadow=int(shadow),
        physicsClientId=client,
    )
    return (
        np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4),
        np.asarray(zbuf, dtype=np.float32).reshape(h, w),
        np.asarray(seg, dtype=np.int64).reshape(h, w),
    )
