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


# a pair is left out only where its bounding spheres are this much farther apart than the
# best distance so far (coal's answer may sit below the exact distance by its tolerance)
PRUNE_SLACK_M = 1e-4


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
    bound: float = np.inf  # radius of a sphere about tf's origin that holds the body
    centre: np.ndarray | None = None  # tf's origin (world)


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
                bound=float(g.radii[k] + 0.5 * np.linalg.norm(g.b_local[k] - g.a_local[k])),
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
            bound=float(0.5 * np.linalg.norm(size)),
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
            body.centre = 0.5 * (a[k] + b[k])
        if self.held is not None:
            T = poses[len(self.links) - 1] @ self.held.T_link_part
            self.held.tf = coal.Transform3s(T[:3, :3], T[:3, 3])
            self.held.centre = T[:3, 3].copy()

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
        self._static_bound: dict[str, tuple[np.ndarray, float]] = {}
        for box in cell.static:
            self.add_box(box)
        self.octree: coal.OcTree | None = None
        self._octree_box: tuple[np.ndarray, np.ndarray] | None = None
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
        size = np.asarray(box.size, float)
        self._static_bound[box.name] = (T[:3, 3].copy(), float(0.5 * np.linalg.norm(size)))

    def remove_box(self, name: str) -> None:
        self.static.pop(name, None)
        self._static_bound.pop(name, None)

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
        # coal's voxels sit on its own grid: each holds its point but may reach a whole
        # voxel beyond it
        h = self.octree_resolution
        self._octree_box = (pts.min(axis=0) - h, pts.max(axis=0) + h) if len(pts) else None

    # -- queries ----------------------------------------------------------------------------
    def _dist(self, g1, t1, g2, t2) -> tuple[float, np.ndarray, np.ndarray]:
        self._res.clear()
        d = coal.distance(g1, t1, g2, t2, self._req, self._res)
        return float(d), self._res.getNearestPoint1().copy(), self._res.getNearestPoint2().copy()

    @staticmethod
    def _bounds(bodies: list[_Body]) -> tuple[np.ndarray, np.ndarray]:
        """Each body's bounding sphere: centres (N,3, NaN where not placed), radii (N,)."""
        c = np.array([b.centre if b.centre is not None else (np.nan,) * 3 for b in bodies])
        return c.reshape(-1, 3), np.array([b.bound for b in bodies], dtype=float)

    @staticmethod
    def _sphere_gaps(a: tuple, b: tuple) -> tuple[np.ndarray, list]:
        """For two sets of spheres (centres, radii): the distances between centres (A,B)
        and the lower bounds on the bodies' distances (lists, for the loops over pairs)."""
        centre = np.sqrt(((a[0][:, None, :] - b[0][None, :, :]) ** 2).sum(axis=2))
        return centre, (centre - a[1][:, None] - b[1][None, :]).tolist()

    def _env_bounds(self, own: list[_Body]) -> tuple[list[str], list, list, np.ndarray]:
        """Static names, the sphere lower bounds (own body x static, lists), each own body's
        lower bound to the occupied voxels' box, and the centre distances (array)."""
        names = list(self.static)
        oc, orad = self._bounds(own)
        sc = np.array([self._static_bound[n][0] for n in names]).reshape(-1, 3)
        sr = np.array([self._static_bound[n][1] for n in names], dtype=float)
        centre, lower = self._sphere_gaps((oc, orad), (sc, sr))
        if self._octree_box is None:
            octree = [-np.inf] * len(own)
        else:
            lo, hi = self._octree_box
            out = np.maximum(np.maximum(lo - oc, oc - hi), 0.0)
            octree = (np.sqrt((out * out).sum(axis=1)) - orad).tolist()
        return names, lower, octree, centre

    def distances(self, q: np.ndarray | None = None, max_env: float = np.inf) -> SceneDistances:
        """Signed distances at own configuration q (default: the stored one).

        coal is asked only about the pairs that can win: a pair whose bounding spheres are
        farther apart (by `PRUNE_SLACK_M`) than the best distance so far, or than the
        nearest pair of body centres (each centre lies inside its capsule or box, so some
        pair is at least that near), cannot give the least distance. The answers are those
        of asking every pair (tests/planning/test_scene_pruning.py)."""
        if q is not None:
            self.own.place(q)
        own = self.own.all_bodies()
        links = self.own.robot.geometry.links
        inf = float("inf")
        slack = PRUNE_SLACK_M
        best_env: NearestPair | None = None
        d_env = inf
        names, lower, octree_lower, centre = self._env_bounds(own)
        use = [
            [
                (link := links[b.link] if b.link >= 0 else None) not in self.env_ignore_links
                and not (link in MOUNT_LINKS and self.name in self.static[n][2].mount_for)
                for n in names
            ]
            for b in own
        ]
        cap = float(np.nanmin(centre[np.array(use, dtype=bool).reshape(centre.shape)],
                              initial=inf))  # fmt: skip
        for i, body in enumerate(own):
            link = links[body.link] if body.link >= 0 else None
            if link in self.env_ignore_links:
                continue
            for j, name in enumerate(names):
                if not use[i][j] or lower[i][j] > min(d_env, cap) + slack:
                    continue
                geom, tf, _ = self.static[name]
                d, pa, pb = self._dist(body.geom, body.tf, geom, tf)
                if d < d_env:
                    d_env, best_env = d, NearestPair("env", body.name, name, d, pa, pb)
            if self.octree is not None and not octree_lower[i] > min(d_env, cap) + slack:
                d, pa, pb = self._dist(body.geom, body.tf, self.octree, coal.Transform3s())
                if d < d_env:
                    d_env, best_env = d, NearestPair("env", body.name, "octomap", d, pa, pb)
        d_self, best_self = inf, None
        bodies = self.own.bodies
        pairs = list(self._self_pairs)
        held = self.own.held
        if held is not None:
            pairs += [(len(bodies), k) for k in self._held_self_links]
        every = bodies + ([held] if held is not None else [])
        lower_self, caps = [], []
        if pairs:
            c, r = self._bounds(every)
            ii, jj = np.array(pairs).T
            gap = np.sqrt(((c[ii] - c[jj]) ** 2).sum(axis=1))
            n_arm = len(self._self_pairs)
            # the arm's own pairs cannot all be farther apart than their nearest centres
            caps = [float(np.nanmin(gap[:n_arm], initial=inf))] * n_arm
            caps += [inf] * (len(pairs) - n_arm)
            lower_self = (gap - r[ii] - r[jj]).tolist()
        for k, (i, j) in enumerate(pairs):
            if lower_self[k] > min(d_self, caps[k]) + slack:
                continue
            a, b = every[i], every[j]
            d, pa, pb = self._dist(a.geom, a.tf, b.geom, b.tf)
            if d < d_self:
                d_self, best_self = d, NearestPair("self", a.name, b.name, d, pa, pb)
        d_robot, best_robot = inf, None
        own_spheres = self._bounds(own)
        for rep in self.replicas.values():
            others = rep.all_bodies()
            centre, lower = self._sphere_gaps(own_spheres, self._bounds(others))
            cap = float(np.nanmin(centre, initial=inf))
            for i, body in enumerate(own):
                for j, other in enumerate(others):
                    if lower[i][j] > min(d_robot, cap) + slack:
                        continue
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
        always close at the joints; `include_static=False` leaves out the static cell).
        Pairs whose bounding spheres are farther apart than epsilon, or than the best pair
        so far, are not asked (as in `distances`)."""
        if q is not None:
            self.own.place(q)
        links = self.own.robot.geometry.links
        own = self.own.all_bodies()
        slack = PRUNE_SLACK_M
        names, lower, octree_lower, _ = self._env_bounds(own)
        own_spheres = self._bounds(own)
        reps = [rep.all_bodies() for rep in self.replicas.values()]
        rep_lower = [self._sphere_gaps(own_spheres, self._bounds(o))[1] for o in reps]
        out: list[NearestPair] = []
        for i, body in enumerate(own):
            link = links[body.link] if body.link >= 0 else None
            best: NearestPair | None = None
            if link not in self.env_ignore_links:
                for j, name in enumerate(names if include_static else ()):
                    geom, tf, box = self.static[name]
                    if link in MOUNT_LINKS and self.name in box.mount_for:
                        continue
                    near = epsilon if best is None else min(epsilon, best.distance)
                    if lower[i][j] > near + slack:
                        continue
                    d, pa, pb = self._dist(body.geom, body.tf, geom, tf)
                    if d < epsilon and (best is None or d < best.distance):
                        best = NearestPair("env", body.name, name, d, pa, pb)
                near = epsilon if best is None else min(epsilon, best.distance)
                if self.octree is not None and not octree_lower[i] > near + slack:
                    d, pa, pb = self._dist(body.geom, body.tf, self.octree, coal.Transform3s())
                    if d < epsilon and (best is None or d < best.distance):
                        best = NearestPair("env", body.name, "octomap", d, pa, pb)
            if best is not None:
                out.append(best)
            best = None
            for others, low in zip(reps, rep_lower, strict=True):
                for j, other in enumerate(others):
                    near = epsilon if best is None else min(epsilon, best.distance)
                    if low[i][j] > near + slack:
                        continue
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
