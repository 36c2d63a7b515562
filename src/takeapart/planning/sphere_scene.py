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
from typing import Protocol

import numpy as np

from takeapart.planning.segments import norm3, point_segment_distance, segment_segment_distance
from takeapart.robots.batch_fk import BatchFK
from takeapart.robots.urdf import MOUNT_LINKS
from takeapart.world.cell import Box, Cell, CellRobot


class DistanceFieldLike(Protocol):
    def distance(self, points: np.ndarray) -> np.ndarray: ...


def box_signed_distance(points: np.ndarray, T_world_box: np.ndarray, size) -> np.ndarray:
    """Exact signed distance from points (..., 3) to an oriented box (negative inside)."""
    R, c = T_world_box[:3, :3], T_world_box[:3, 3]
    q = np.abs((points - c) @ R) - 0.5 * np.asarray(size)
    return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)


def box_cover_spheres(size, max_radius: float = 0.03) -> tuple[np.ndarray, np.ndarray]:
    """Spheres (centres in the box frame, radii) whose union contains the box: the box cut
    into cells, one sphere per cell with the cell's half diagonal as radius."""
    size = np.asarray(size, dtype=float)
    n = np.maximum(1, np.ceil(size / (2 * max_radius / np.sqrt(3)))).astype(int)
    cell = size / n
    axes = [(np.arange(k) + 0.5) * cell[i] - size[i] / 2 for i, k in enumerate(n)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return grid, np.full(len(grid), 0.5 * float(np.linalg.norm(cell)))


@dataclass
class _Arm:
    robot: CellRobot
    fk: BatchFK
    held_local: np.ndarray | None = None  # held part's cover spheres in the tool frame
    held_radii: np.ndarray | None = None
    q: np.ndarray | None = None
    state: dict | None = None  # world geometry at q (replicas)

    def geometry(self, Q: np.ndarray) -> dict:
        """World capsules (a, b: (N, C, 3)), arm spheres (N, S, 3) and held spheres."""
        poses = self.fk.link_poses(Q)
        g = self.robot.geometry
        R = poses[:, g.link_index][..., :3, :3]
        p = poses[:, g.link_index][..., :3, 3]
        a = (R @ g.a_local[:, :, None])[..., 0] + p
        b = (R @ g.b_local[:, :, None])[..., 0] + p
        si = g.spheres.link_index
        Rs = poses[:, si][..., :3, :3]
        ps = poses[:, si][..., :3, 3]
        s = (Rs @ g.spheres.centers_local[:, :, None])[..., 0] + ps
        out = {"a": a, "b": b, "r": g.radii, "s": s, "sr": g.spheres.radii}
        if self.held_local is not None:
            Rt, pt = poses[:, 7, :3, :3], poses[:, 7, :3, 3]
            out["h"] = np.einsum("nij,sj->nsi", Rt, self.held_local) + pt[:, None, :]
            out["hr"] = self.held_radii
        return out


@dataclass(frozen=True)
class BatchDistances:
    d_env: np.ndarray  # (N,)
    d_self: np.ndarray
    d_robot: np.ndarray

    @property
    def d_total(self) -> np.ndarray:
        return np.minimum(np.minimum(self.d_env, self.d_self), self.d_robot)


def _capsules_vs_capsules(x: dict, y: dict) -> np.ndarray:
    """Min over all capsule pairs of two arms: (N,) (y may have batch size 1)."""
    d = segment_segment_distance(
        x["a"][:, :, None], x["b"][:, :, None], y["a"][:, None], y["b"][:, None]
    )
    return (d - x["r"][None, :, None] - y["r"][None, None, :]).min(axis=(1, 2))


def _spheres_vs_capsules(s: np.ndarray, sr: np.ndarray, y: dict) -> np.ndarray:
    d = point_segment_distance(s[:, :, None], y["a"][:, None], y["b"][:, None])
    return (d - sr[None, :, None] - y["r"][None, None, :]).min(axis=(1, 2))


def _spheres_vs_spheres(s1, r1, s2, r2) -> np.ndarray:
    d = norm3(s1[:, :, None] - s2[:, None])
    return (d - r1[None, :, None] - r2[None, None, :]).min(axis=(1, 2))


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
        self._static_cache: tuple | None = None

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
        self._static_cache = None

    def remove_box(self, name: str) -> None:
        self.boxes.pop(name, None)
        self._static_cache = None

    def set_field(self, field: DistanceFieldLike | None) -> None:
        """The occupancy map's distance field (must never over-estimate)."""
        self.field = field

    # -- queries ----------------------------------------------------------------------------
    def _static_arrays(self):
        if self._static_cache is None:
            boxes = list(self.boxes.values())
            # all box rotations side by side: one GEMM maps points into every box frame
            R = np.concatenate([b.T_world_box[:3, :3] for b in boxes], axis=1).reshape(3, -1)
            c = np.concatenate([b.T_world_box[:3, 3] @ b.T_world_box[:3, :3] for b in boxes])
            h = np.concatenate([0.5 * np.asarray(b.size, float) for b in boxes])
            mounts = np.array([self.name in b.mount_for for b in boxes], dtype=bool)
            self._static_cache = (R, c, h, len(boxes), mounts)
        return self._static_cache

    def env_distance(
        self, centers: np.ndarray, radii: np.ndarray, skip_mounts: np.ndarray | None = None
    ) -> np.ndarray:
        """Per sphere (..., S): distance to the static boxes and the field, minus radius.
        Spheres flagged in `skip_mounts` (S,) ignore the robot's own mount."""
        R, c, h, nb, mounts = self._static_arrays()
        shape = centers.shape[:-1]
        pts = centers.reshape(-1, 3)
        d = np.full(len(pts), np.inf)
        if nb:
            q = (np.abs(pts @ R - c) - h).reshape(-1, nb, 3)
            qx, qy, qz = q[..., 0], q[..., 1], q[..., 2]
            out = norm3(np.maximum(q, 0.0))
            inside = np.minimum(np.maximum(np.maximum(qx, qy), qz), 0.0)
            box_d = (out + inside).reshape(*shape, nb)
            if skip_mounts is not None and mounts.any():
                box_d = np.where(skip_mounts[:, None] & mounts[None, :], np.inf, box_d)
            d = box_d.min(axis=-1).reshape(-1)
        if self.field is not None:
            d = np.minimum(d, self.field.distance(pts))
        return d.reshape(shape) - radii

    def distances_batch(self, Q: np.ndarray) -> BatchDistances:
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        x = self.own.geometry(Q)
        es = self._env_spheres
        d_env = self.env_distance(x["s"][:, es], x["sr"][es], self._mount_spheres).min(axis=1)
        i, j = self._self_i, self._self_j
        d_self = (
            segment_segment_distance(x["a"][:, i], x["b"][:, i], x["a"][:, j], x["b"][:, j])
            - x["r"][i]
            - x["r"][j]
        ).min(axis=1, initial=np.inf)
        if "h" in x:
            d_env = np.minimum(d_env, self.env_distance(x["h"], x["hr"]).min(axis=1))
            k = self._held_vs_caps
            sub = {"a": x["a"][:, k], "b": x["b"][:, k], "r": x["r"][k]}
            d_self = np.minimum(d_self, _spheres_vs_capsules(x["h"], x["hr"], sub))
        d_robot = np.full(len(Q), np.inf)
        for arm in self.replicas.values():
            y = arm.state
            if y is None:
                continue
            d_robot = np.minimum(d_robot, _capsules_vs_capsules(x, y))
            if "h" in y:
                d_robot = np.minimum(d_robot, _spheres_vs_capsules(y["h"], y["hr"], x))
            if "h" in x:
                d_robot = np.minimum(d_robot, _spheres_vs_capsules(x["h"], x["hr"], y))
                if "h" in y:
                    d_robot = np.minimum(
                        d_robot, _spheres_vs_spheres(x["h"], x["hr"], y["h"], y["hr"])
                    )
        return BatchDistances(d_env, d_self, d_robot)

    def d_total(self, q: np.ndarray) -> float:
        return float(self.distances_batch(q).d_total[0])
