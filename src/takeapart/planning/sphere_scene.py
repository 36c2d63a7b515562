"""The fast, conservative planning scene, batched over configurations in numpy.

Written by hand because no library on PyPI does this for a numpy planner: the idea is
cuRobo's and VAMP's (robots as spheres, the world as a signed distance field), the code ours.

- arm against arm (own links, replicas, self): the capsules themselves, by the closed-form
  segment distance (`takeapart.planning.segments`): exact, not an approximation;
- arm against the world: each arm's covering spheres (`takeapart.robots.geometry`: the spheres
  contain the capsules) against the static cell's oriented boxes (exact signed point-box
  distance) and the occupancy map's distance field (which never over-estimates);
- a held part: a set of spheres that covers its box.

Hence every distance here is at most the exact `PlanningScene` distance for the same pair
whenever that distance is positive: a state this scene accepts with margin d_min is at least
d_min clear in the exact scene. The price is the spheres' inflation (under 8 mm) plus the
field's error bound, on environment distances only.

`distances_batch(Q)` costs one vectorised FK and a few array operations for all rows of Q.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from takeapart.planning import kernels
from takeapart.robots.batch_fk import BatchFK
from takeapart.robots.urdf import MOUNT_LINKS
from takeapart.world.cell import Box, Cell, CellRobot

if TYPE_CHECKING:
    from takeapart.robots.tools import Tool


class DistanceFieldLike(Protocol):
    def distance(self, points: np.ndarray) -> np.ndarray: ...


def box_signed_distance(points: np.ndarray, T_world_box: np.ndarray, size) -> np.ndarray:
    """Exact signed distance from points (..., 3) to an oriented box (negative inside)."""
    R, c = T_world_box[:3, :3], T_world_box[:3, 3]
    q = np.abs((points - c) @ R) - 0.5 * np.asarray(size)
    return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)


COVER_MAX_BULGE_M = 0.012  # how far a held part's cover may reach past its side faces
COVER_MAX_SPHERES = 48


def box_cover_spheres(size, max_radius: float = 0.045) -> tuple[np.ndarray, np.ndarray]:
    """Spheres (centres in the box frame, radii) whose union contains the box: the box cut
    into n_x * n_y * n_z equal cells, one sphere per cell with the cell's half diagonal as
    radius. The cuts go to the longest cell edge until the radius is at most `max_radius`,
    then to whichever edge helps most until the cover reaches at most `COVER_MAX_BULGE_M`
    past the side faces (x, y: where the neighbours of a part set down stand), with at most
    `COVER_MAX_SPHERES` spheres. A flat part (a leaf-cell module, 35 mm thick) is one layer
    of spheres, not a grid of cubes; a thin cable 2.2 cm across is a row of 2 cm spheres,
    not four of 4 cm (which reached 3 cm past its sides and needed a 6 cm gap between cables
    set down)."""
    size = np.asarray(size, dtype=float)
    n = np.ones(3, dtype=int)

    def radius(n: np.ndarray) -> float:
        return 0.5 * float(np.linalg.norm(size / n))

    def bulge(n: np.ndarray) -> float:
        r = radius(n)
        return max(r - 0.5 * size[i] / n[i] for i in (0, 1))

    while radius(n) > max_radius:
        n[int(np.argmax(size / n))] += 1
    while bulge(n) > COVER_MAX_BULGE_M:
        tries = [n + np.eye(3, dtype=int)[k] for k in range(3)]
        tries = [m for m in tries if int(np.prod(m)) <= COVER_MAX_SPHERES]
        best = min(tries, key=bulge, default=None)
        if best is None or bulge(best) >= bulge(n) - 1e-6:
            break  # thinner cells no longer help (the thickness decides) or too many
        n = best
    cell = size / n
    axes = [(np.arange(k) + 0.5) * cell[i] - size[i] / 2 for i, k in enumerate(n)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return grid, np.full(len(grid), 0.5 * float(np.linalg.norm(cell)))


MONITOR_CONTACT_MARGIN_M = 0.01  # execution.monitor's contact margin (its default)
SET_DOWN_TOLERANCE_M = 0.02  # where a part held from a detected grasp lands, about its slot


def cover_bulge_m(size) -> float:
    """How far the held-part cover (`box_cover_spheres`) reaches past the box's side faces."""
    size = np.asarray(size, dtype=float)
    grid, radii = box_cover_spheres(size)
    return float(max(np.max(np.abs(grid[:, i]) + radii) - size[i] / 2 for i in (0, 1)))


def set_down_gap_m(sizes, tool: Tool | None = None) -> float:
    """The gap between neighbouring parts that a straight set-down needs: the monitor sees the
    held part as its cover spheres, which bulge past its sides (`cover_bulge_m`; 1.7 cm for a
    35 mm leaf-cell module), it stops at its contact margin, and the part lands within
    `SET_DOWN_TOLERANCE_M` of its slot. With less (0.03 m), four modules side by side ended
    `stop: predicted contact d=0.003` above the slot (issue 15). `sizes`: the class's part
    sizes (3,) each; the largest bulge decides. With `tool` (the class's, given where the area
    holds more than one part), what of the tool reaches past the part beside a neighbour as
    tall as it (`tool_reach_past_m`) counts too: three-finger fingers 6 cm round a 15 mm screw
    stopped 1 cm above the screw set down 6.7 cm away."""
    bulge = max(cover_bulge_m(s) for s in sizes) if len(sizes) else 0.0
    if tool is not None and len(sizes):
        bulge = max(bulge, max(tool_reach_past_m(tool, s) for s in sizes))
    return bulge + MONITOR_CONTACT_MARGIN_M + SET_DOWN_TOLERANCE_M


def tool_reach_past_m(tool: Tool, size) -> float:
    """How far the tool's capsules reach past the sides of a part it sets down, counting the
    capsules that come lower than the contact margin and the set-down tolerance above the
    part's top face (a neighbour as tall as the part meets those): the largest distance from
    the tool's axis (capsule end plus radius) less half the part's shorter side. The TCP of a
    finger tool stands `FINGER_STANDOFF_M` above the top face (`grasping.top_down_grasp`),
    a suction cup's on it."""
    from takeapart.grasping import FINGER_STANDOFF_M

    size = np.asarray(size, dtype=float)
    tcp_z = float(tool.tcp_offset[2])  # flange z of the TCP (z out of the flange: down)
    standoff = FINGER_STANDOFF_M if tool.grasp == "fingers" else 0.0
    reach = 0.0
    for c in tool.capsules:
        lowest = max(c.a[2], c.b[2]) + c.radius
        above_top = standoff - (lowest - tcp_z)
        if above_top < MONITOR_CONTACT_MARGIN_M + SET_DOWN_TOLERANCE_M:
            axis = max(float(np.hypot(c.a[0], c.a[1])), float(np.hypot(c.b[0], c.b[1])))
            reach = max(reach, axis + c.radius)
    return max(0.0, reach - 0.5 * float(min(size[0], size[1])))


@dataclass
class _Arm:
    robot: CellRobot
    fk: BatchFK
    held_local: np.ndarray | None = None  # held part's cover spheres in the tool frame
    held_radii: np.ndarray | None = None
    q: np.ndarray | None = None
    state: dict | None = None  # world geometry at q (replicas)

    def geometry(self, Q: np.ndarray) -> dict:
        """World capsules (a, b: (N, C, 3)), arm spheres (N, S, 3) and held spheres (N, H, 3),
        from one compiled pass over Q (`kernels.arm_geometry`)."""
        g = self.robot.geometry
        p = self.robot.params
        n = Q.shape[0]
        held = self.held_local if self.held_local is not None else np.zeros((0, 3))
        out = {
            "a": np.empty((n, len(g.radii), 3)),
            "b": np.empty((n, len(g.radii), 3)),
            "r": g.radii,
            "s": np.empty((n, len(g.spheres.radii), 3)),
            "sr": g.spheres.radii,
            "h": np.empty((n, len(held), 3)),
            "hr": self.held_radii if self.held_radii is not None else np.zeros(0),
        }
        kernels.arm_geometry(
            np.ascontiguousarray(Q, dtype=np.float64),
            self.fk.T_world_base,
            np.asarray(p.d, float),
            np.asarray(p.a, float),
            np.asarray(p.alpha, float),
            g.link_index,
            g.a_local,
            g.b_local,
            g.spheres.link_index,
            g.spheres.centers_local,
            np.ascontiguousarray(held),
            out["a"],
            out["b"],
            out["s"],
            out["h"],
        )
        return out


def arm_arm_min(x: dict, y: dict, out: np.ndarray) -> None:
    """out[k] = min(out[k], the distance between arm geometries x[k] and y[k] (`_Arm.geometry`:
    capsules and held spheres); y may have batch 1)."""
    kernels.capsules_min(x["a"], x["b"], x["r"], y["a"], y["b"], y["r"], out)
    if y["h"].shape[1] > 0:
        kernels.spheres_capsules_min(
            y["h"], y["hr"], x["a"], x["b"], x["r"], np.arange(len(x["r"])), out
        )
    if x["h"].shape[1] > 0:
        kernels.spheres_capsules_min(
            x["h"], x["hr"], y["a"], y["b"], y["r"], np.arange(len(y["r"])), out
        )
        if y["h"].shape[1] > 0:
            kernels.spheres_spheres_min(x["h"], x["hr"], y["h"], y["hr"], out)


@dataclass(frozen=True)
class BatchDistances:
    d_env: np.ndarray  # (N,) min of d_static and d_map
    d_self: np.ndarray
    d_robot: np.ndarray
    d_static: np.ndarray | None = None  # the static cell's boxes
    d_map: np.ndarray | None = None  # the occupancy map's field (outside the allowed region)

    @property
    def d_total(self) -> np.ndarray:
        return np.minimum(np.minimum(self.d_env, self.d_self), self.d_robot)


class SphereScene:
    """Robot `robot`'s fast scene; same contents and updates as `PlanningScene`."""

    def __init__(self, cell: Cell, robot: str, env_ignore_links: tuple[str, ...] = ("base_link",)):
        self.cell = cell
        self.name = robot
        own = cell.robot(robot)
        self.own = _Arm(own, BatchFK(own.params, own.T_world_base))
        self.replicas = {
            r.name: _Arm(r, BatchFK(r.params, r.T_world_base))
            for r in cell.robots
            if r.name != robot
        }
        for name in self.replicas:
            self.set_joint_state(name, cell.robot(name).home)
        self.boxes: dict[str, Box] = {b.name: b for b in cell.static}
        self.field: DistanceFieldLike | None = None
        g = own.geometry
        links = g.links
        ignore = [links.index(n) for n in env_ignore_links if n in links]
        self._env_spheres = np.flatnonzero(~np.isin(g.spheres.link_index, ignore))
        mount = [links.index(n) for n in MOUNT_LINKS]
        self._mount_spheres = np.isin(g.spheres.link_index[self._env_spheres], mount)
        self._self_i = g.self_pairs[:, 0]
        self._self_j = g.self_pairs[:, 1]
        hang = [links.index("wrist_3_link"), links.index("tool_link")]
        self._held_vs_caps = np.flatnonzero(~np.isin(g.link_index, hang))
        self._box_cache: tuple | None = None
        self._allow: tuple[np.ndarray, np.ndarray] | None = None
        # extra clearance demanded from the occupancy map (a replanner keeps paths away from
        # things that move); 0 for the monitor, which must see true distances
        self.map_margin = 0.0

    # -- updates ----------------------------------------------------------------------------
    def set_joint_state(self, robot: str, q: np.ndarray) -> None:
        arm = self.own if robot == self.name else self.replicas[robot]
        arm.q = np.asarray(q, dtype=float).copy()
        arm.state = arm.geometry(arm.q[None])

    def attach(self, part_id: str, size, T_tcp_part: np.ndarray) -> None:
        self._attach(self.own, size, T_tcp_part)

    def detach(self) -> None:
        self.own.held_local = self.own.held_radii = None

    def set_replica_attachment(self, robot: str, part_id, size=None, T_tcp_part=None) -> None:
        arm = self.replicas[robot]
        if part_id is None:
            arm.held_local = arm.held_radii = None
        else:
            self._attach(arm, size, T_tcp_part)
        if arm.q is not None:
            self.set_joint_state(robot, arm.q)

    @staticmethod
    def _attach(arm: _Arm, size, T_tcp_part) -> None:
        centers, radii = box_cover_spheres(size)
        T_tool_part = arm.robot.tool.T_flange_tcp @ np.asarray(T_tcp_part, float)
        arm.held_local = centers @ T_tool_part[:3, :3].T + T_tool_part[:3, 3]
        arm.held_radii = radii

    def add_box(self, box: Box) -> None:
        self.boxes[box.name] = box
        self._box_cache = None

    def remove_box(self, name: str) -> None:
        self.boxes.pop(name, None)
        self._box_cache = None

    def set_field(self, field: DistanceFieldLike | None) -> None:
        """The occupancy map's distance field (must never over-estimate)."""
        self.field = field

    # -- queries ----------------------------------------------------------------------------
    def distances_batch(self, Q: np.ndarray) -> BatchDistances:
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        n = len(Q)
        x = self.own.geometry(Q)
        d_static = np.full(n, np.inf)
        d_map = np.full(n, np.inf)
        d_self = np.full(n, np.inf)
        d_robot = np.full(n, np.inf)
        es = self._env_spheres
        S_env = np.ascontiguousarray(x["s"][:, es])
        self._env_min(S_env, x["sr"][es], self._mount_spheres, d_static, d_map)
        kernels.capsule_pairs_min(x["a"], x["b"], x["r"], self._self_i, self._self_j, d_self)
        has_held = x["h"].shape[1] > 0
        if has_held:
            no_mount = np.zeros(x["h"].shape[1], np.bool_)
            self._env_min(x["h"], x["hr"], no_mount, d_static, d_map)
            kernels.spheres_capsules_min(
                x["h"], x["hr"], x["a"], x["b"], x["r"], self._held_vs_caps, d_self
            )
        for arm in self.replicas.values():
            if arm.state is not None:
                arm_arm_min(x, arm.state, d_robot)
        if self.map_margin:
            d_map = d_map - self.map_margin
        d_env = np.minimum(d_static, d_map)
        return BatchDistances(d_env, d_self, d_robot, d_static, d_map)

    def set_allowed_region(self, lo: np.ndarray | None, hi: np.ndarray | None = None) -> None:
        """An axis-aligned world box in which the occupancy map is ignored (the target's
        approach volume: the tool is meant to meet the part there); None clears it."""
        if lo is None:
            self._allow = None
        else:
            self._allow = (np.asarray(lo, float).copy(), np.asarray(hi, float).copy())

    def _env_min(self, S, SR, skip_mount, out_static, out_map) -> None:
        R, c, h, mounts = self._box_arrays()
        if len(c):
            kernels.spheres_boxes_min(S, SR, skip_mount, R, c, h, mounts, out_static)
        f = self.field
        if f is None:
            return
        if hasattr(f, "kernel_arrays"):
            lo, hi = self._allow if self._allow is not None else (np.zeros(3), np.zeros(3))
            kernels.spheres_field_min(
                S, SR, *f.kernel_arrays(), lo, hi, self._allow is not None, out_map
            )
        else:  # any other field: its own (numpy) query
            fd = f.distance(S.reshape(-1, 3)).reshape(S.shape[:2]) - SR
            if self._allow is not None:
                lo, hi = self._allow
                inside = np.all((S >= lo) & (S <= hi), axis=-1)
                fd = np.where(inside, np.inf, fd)
            np.minimum(out_map, fd.min(axis=1), out=out_map)

    def _box_arrays(self):
        if self._box_cache is None:
            boxes = list(self.boxes.values())
            R = np.array([b.T_world_box[:3, :3] for b in boxes]).reshape(-1, 3, 3)
            c = np.array([b.T_world_box[:3, 3] for b in boxes]).reshape(-1, 3)
            h = np.array([0.5 * np.asarray(b.size, float) for b in boxes]).reshape(-1, 3)
            mounts = np.array([self.name in b.mount_for for b in boxes], dtype=np.bool_)
            self._box_cache = (R, c, h, mounts)
        return self._box_cache

    def d_total(self, q: np.ndarray) -> float:
        return float(self.distances_batch(q).d_total[0])
