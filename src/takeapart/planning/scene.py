"""The planning scene (digital twin) of one robot, on coal (FCL's maintained successor).

As in the paper (Fig. 3: "each URDF embeds a replica of the other robot"), robot R_j's scene
holds its own links, a replica of every other robot driven by that robot's joint state, the
static cell, the part it holds (attached to its TCP after a grasp) and the occupancy map. A
query at a configuration q of the own arm gives the signed distances of the paper's
"System Configuration" section:

    d_env   own links and held part  vs  static cell and occupancy map
    d_self  own links vs own links (pairs the allowed-collision matrix keeps), held part vs arm
    d_robot own links and held part  vs  every replica (and what the replica holds)
    d_total = min(d_env, d_self, d_robot)

with the nearest point pair of the closest contact (for markers and the avoidance vector).
Only the planner's own knowledge enters: joint states, the occupancy map built from the depth
camera, the static cell from its CAD, and what perception reported. The simulated world never
leaks in.

Every capsule, box and the octree is a coal object; the query loops over the pairs in Python
(about a microsecond each in coal). The fast approximation for inner loops, spheres against a
distance field, lives in `takeapart.planning.sphere_scene` and is tested against this one.
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np

from takeapart.robots.tools import TOOL_LINK
from takeapart.robots.urdf import MOUNT_LINKS
from takeapart.world.cell import Box, Cell, CellRobot

_Z = np.array([0.0, 0.0, 1.0])


def _rotation_z_to(d: np.ndarray) -> np.ndarray:
    """The rotation taking z to d's direction (Rodrigues' form of the shortest arc), written
    out by hand: np.cross costs microseconds on 3-vectors and this runs for every capsule of
    every placement."""
    x, y, z = float(d[0]), float(d[1]), float(d[2])
    n = (x * x + y * y + z * z) ** 0.5
    if n < 1e-12:
        return np.eye(3)
    x, y, z = x / n, y / n, z / n
    if z < -1 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    # v = z_axis x d = (-y, x, 0), c = z; R = I + [v]x + [v]x^2 / (1 + c)
    k = 1.0 / (1.0 + z)
    return np.array(
        [
            [1.0 - x * x * k, -x * y * k, x],
            [-x * y * k, 1.0 - y * y * k, y],
            [-x, -y, z],
        ]
    )


def capsule_transform(a: np.ndarray, b: np.ndarray) -> coal.Transform3s:
    """coal's capsule is along z, centred: the transform that puts it on segment a-b."""
    return coal.Transform3s(_rotation_z_to(b - a), 0.5 * (a + b))


@dataclass(frozen=True)
class NearestPair:
    kind: str  # "env", "self", "robot"
    a: str  # own body, e.g. "r1/wrist_3_link" or "r1/held:cable_1"
    b: str  # the other body: "table", "octomap", "r2/forearm_link", ...
    distance: float
    point_a: np.ndarray
    point_b: np.ndarray


@dataclass(frozen=True)
class SceneDistances:
    d_env: float
    d_self: float
    d_robot: float
    nearest: NearestPair | None  # the pair that gives d_total
    nearest_env: NearestPair | None = None
    nearest_robot: NearestPair | None = None

    @property
    def d_total(self) -> float:
        return min(self.d_env, self.d_self, self.d_robot)


@dataclass
class _Body:
    name: str
    geom: coal.CollisionGeometry
    link: int  # collision-link index within its arm, -1 for a held part
    a_local: np.ndarray | None = None
    b_local: np.ndarray | None = None
    T_link_part: np.ndarray | None = None  # held part's pose in the tool frame
    tf: coal.Transform3s | None = None


class _ArmBodies:
    """The coal capsules of one arm (and its held part), placed from a joint configuration."""

    def __init__(self, robot: CellRobot):
        self.robot = robot
        g = robot.geometry
        self.links = g.links
        self.bodies = [
            _Body(
                f"{robot.name}/{g.links[g.link_index[k]]}",
                coal.Capsule(float(g.radii[k]), float(np.linalg.norm(g.b_local[k] - g.a_local[k]))),
                int(g.link_index[k]),
                g.a_local[k],
                g.b_local[k],
            )
            for k in range(len(g.capsules))
        ]
        self.held: _Body | None = None
        self.held_id: str | None = None
        self.q: np.ndarray | None = None

    def attach(self, part_id: str, size: np.ndarray, T_tcp_part: np.ndarray) -> None:
        T_flange_tcp = self.robot.tool.T_flange_tcp
        size = np.asarray(size, dtype=float)
        self.held = _Body(
            f"{self.robot.name}/held:{part_id}",
            coal.Box(*size.tolist()),
            -1,
            T_link_part=T_flange_tcp @ np.asarray(T_tcp_part, dtype=float),
        )
        self.held_id = part_id
        if self.q is not None:
            self.place(self.q)

    def detach(self) -> None:
        self.held = None
        self.held_id = None

    def place(self, q: np.ndarray) -> None:
        self.q = np.asarray(q, dtype=float).copy()
        poses = self.robot.kinematics.link_poses(self.q)
        a, b, _ = self.robot.geometry.capsules_world(poses)
        for k, body in enumerate(self.bodies):
            body.tf = capsule_transform(a[k], b[k])
        if self.held is not None:
            T = poses[len(self.links) - 1] @ self.held.T_link_part
            self.held.tf = coal.Transform3s(T[:3, :3], T[:3, 3])

    def all_bodies(self) -> list[_Body]:
        return self.bodies + ([self.held] if self.held is not None else [])


class PlanningScene:
    """Robot `robot`'s digital twin (see the module docstring)."""

    def __init__(self, cell: Cell, robot: str, env_ignore_links: tuple[str, ...] = ("base_link",)):
        self.cell = cell
        self.own = _ArmBodies(cell.robot(robot))
        self.name = robot
        self.replicas = {r.name: _ArmBodies(r) for r in cell.robots if r.name != robot}
        for name, rep in self.replicas.items():
            rep.place(cell.robot(name).home)
        self.own.place(self.own.robot.home)
        self.static: dict[str, tuple[coal.CollisionGeometry, coal.Transform3s, Box]] = {}
        for box in cell.static:
            self.add_box(box)
        self.octree: coal.OcTree | None = None
        self.octree_resolution = 0.03
        self._centers = np.zeros((0, 3))
        self._allow: tuple[np.ndarray, np.ndarray] | None = None
        self.env_ignore_links = set(env_ignore_links)
        g = self.own.robot.geometry
        self._self_pairs = [(int(i), int(j)) for i, j in g.self_pairs]
        self._held_self_links = [
            k
            for k, b in enumerate(self.own.bodies)
            if g.links[b.link] not in (TOOL_LINK,) and g.links[b.link] not in ("wrist_3_link",)
        ]
        self._req = coal.DistanceRequest()
        self._req.enable_signed_distance = True
        self._res = coal.DistanceResult()

    # -- scene updates ----------------------------------------------------------------------
    def add_box(self, box: Box) -> None:
        T = box.T_world_box
        self.static[box.name] = (
            coal.Box(*np.asarray(box.size, float).tolist()),
            coal.Transform3s(T[:3, :3], T[:3, 3]),
            box,
        )

    def remove_box(self, name: str) -> None:
        self.static.pop(name, None)

    def set_joint_state(self, robot: str, q: np.ndarray) -> None:
        """Drive the replica of `robot` (or the own arm's stored state) with its joint state."""
        if robot == self.name:
            self.own.place(q)
        else:
            self.replicas[robot].place(q)

    def replica_state(self, robot: str) -> np.ndarray:
        q = self.replicas[robot].q
        assert q is not None
        return q.copy()

    def attach(self, part_id: str, size: np.ndarray, T_tcp_part: np.ndarray) -> None:
        self.own.attach(part_id, size, T_tcp_part)

    def detach(self) -> None:
        self.own.detach()

    def set_replica_attachment(
        self, robot: str, part_id: str | None, size=None, T_tcp_part=None
    ) -> None:
        rep = self.replicas[robot]
        if part_id is None:
            rep.detach()
        else:
            rep.attach(part_id, size, T_tcp_part)

    def set_occupancy(self, occupied_centers: np.ndarray, resolution: float = 0.03) -> None:
        """The occupancy map's occupied voxel centres (world), as a coal octree."""
        self._centers = np.asarray(occupied_centers, dtype=float).reshape(-1, 3)
        self.octree_resolution = resolution
        self._build_octree()

    def set_allowed_region(self, lo: np.ndarray | None, hi: np.ndarray | None = None) -> None:
        """An axis-aligned world box whose voxels are left out of the map (the target's approach
        volume, as `SphereScene.set_allowed_region`); None clears it."""
        self._allow = None if lo is None else (np.asarray(lo, float), np.asarray(hi, float))
        self._build_octree()

    def _build_octree(self) -> None:
        pts = self._centers
        if self._allow is not None and len(pts):
            lo, hi = self._allow
            pts = pts[~np.all((pts >= lo) & (pts <= hi), axis=1)]
        self.octree = coal.makeOctree(pts, self.octree_resolution) if len(pts) else None

    # -- queries ----------------------------------------------------------------------------
    def _dist(self, g1, t1, g2, t2) -> tuple[float, np.ndarray, np.ndarray]:
        self._res.clear()
        d = coal.distance(g1, t1, g2, t2, self._req, self._res)
        return float(d), self._res.getNearestPoint1().copy(), self._res.getNearestPoint2().copy()

    def distances(self, q: np.ndarray | None = None, max_env: float = np.inf) -> SceneDistances:
        """Signed distances at own configuration q (default: the stored one)."""
        if q is not None:
            self.own.place(q)
        own = self.own.all_bodies()
        links = self.own.robot.geometry.links
        inf = float("inf")
        best_env: NearestPair | None = None
        d_env = inf
        for body in own:
            link = links[body.link] if body.link >= 0 else None
            if link in self.env_ignore_links:
                continue
            for name, (geom, tf, box) in self.static.items():
                if link in MOUNT_LINKS and self.name in box.mount_for:
                    continue
                d, pa, pb = self._dist(body.geom, body.tf, geom, tf)
                if d < d_env:
                    d_env, best_env = d, NearestPair("env", body.name, name, d, pa, pb)
            if self.octree is not None:
                d, pa, pb = self._dist(body.geom, body.tf, self.octree, coal.Transform3s())
                if d < d_env:
                    d_env, best_env = d, NearestPair("env", body.name, "octomap", d, pa, pb)
        d_self, best_self = inf, None
        bodies = self.own.bodies
        for i, j in self._self_pairs:
            d, pa, pb = self._dist(bodies[i].geom, bodies[i].tf, bodies[j].geom, bodies[j].tf)
            if d < d_self:
                d_self, best_self = (
                    d,
                    NearestPair("self", bodies[i].name, bodies[j].name, d, pa, pb),
                )
        held = self.own.held
        if held is not None:
            for k in self._held_self_links:
                d, pa, pb = self._dist(held.geom, held.tf, bodies[k].geom, bodies[k].tf)
                if d < d_self:
                    d_self, best_self = d, NearestPair("self", held.name, bodies[k].name, d, pa, pb)
        d_robot, best_robot = inf, None
        for rep in self.replicas.values():
            for body in own:
                for other in rep.all_bodies():
                    d, pa, pb = self._dist(body.geom, body.tf, other.geom, other.tf)
                    if d < d_robot:
                        d_robot = d
                        best_robot = NearestPair("robot", body.name, other.name, d, pa, pb)
        candidates = [p for p in (best_env, best_self, best_robot) if p is not None]
        nearest = min(candidates, key=lambda p: p.distance) if candidates else None
        return SceneDistances(d_env, d_self, d_robot, nearest, best_env, best_robot)

    def pairs_within(
        self, q: np.ndarray | None, epsilon: float, include_static: bool = True
    ) -> list[NearestPair]:
        """For every own body (links and held part), its nearest environment body and its
        nearest body of another robot, when closer than `epsilon`: the near-collision pairs
        whose vectors the avoidance sums (self pairs are left out: the arm's own links are
        always close at the joints; `include_static=False` leaves out the static cell)."""
        if q is not None:
            self.own.place(q)
        links = self.own.robot.geometry.links
        out: list[NearestPair] = []
        for body in self.own.all_bodies():
            link = links[body.link] if body.link >= 0 else None
            best: NearestPair | None = None
            if link not in self.env_ignore_links:
                for name, (geom, tf, box) in self.static.items() if include_static else ():
                    if link in MOUNT_LINKS and self.name in box.mount_for:
                        continue
                    d, pa, pb = self._dist(body.geom, body.tf, geom, tf)
                    if d < epsilon and (best is None or d < best.distance):
                        best = NearestPair("env", body.name, name, d, pa, pb)
                if self.octree is not None:
                    d, pa, pb = self._dist(body.geom, body.tf, self.octree, coal.Transform3s())
                    if d < epsilon and (best is None or d < best.distance):
                        best = NearestPair("env", body.name, "octomap", d, pa, pb)
            if best is not None:
                out.append(best)
            best = None
            for rep in self.replicas.values():
                for other in rep.all_bodies():
                    d, pa, pb = self._dist(body.geom, body.tf, other.geom, other.tf)
                    if d < epsilon and (best is None or d < best.distance):
                        best = NearestPair("robot", body.name, other.name, d, pa, pb)
            if best is not None:
                out.append(best)
        return out

    def in_collision(self, q: np.ndarray | None = None) -> bool:
        return self.distances(q).d_total <= 0.0

    def is_valid(self, q: np.ndarray, d_min: float = 0.0) -> bool:
        return self.distances(q).d_total >= d_min
