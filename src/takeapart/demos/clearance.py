"""The motion bound of the between-samples check: reach bounds L_i of the arm (and held part),
what a joint step needs (`motion_needs`), and the exact capsule distances within and between
the arms (`takeapart.demos`, "Between samples").
"""

from __future__ import annotations

import numpy as np

from takeapart.planning.segments import point_segment_distance, segment_segment_distance
from takeapart.planning.sphere_scene import box_cover_spheres
from takeapart.robots.batch_fk import BatchFK
from takeapart.world.cell import CellRobot


def reach_bounds(robot: CellRobot, held_size: np.ndarray | None = None,
                 T_tcp_part: np.ndarray | None = None) -> np.ndarray:
    """L_i (6,): an upper bound on the distance from joint i's origin to any point of the
    links, tool (and held part) that joint i moves, for every configuration: the sum of the
    fixed distances between consecutive joint origins plus the farthest body point of a link
    from its own origin (triangle inequality). Rotating joint i by dq moves any point by at
    most L_i |dq|."""
    fk = BatchFK(robot.params, robot.T_world_base)
    P = fk.link_poses(robot.home[None])[0]
    o = P[:, :3, 3]
    seg = np.linalg.norm(np.diff(o, axis=0), axis=1)  # (7,): |o_{l+1} - o_l|
    g = robot.geometry
    rho = np.zeros(8)
    ext = np.maximum(np.linalg.norm(g.a_local, axis=1), np.linalg.norm(g.b_local, axis=1))
    for k, li in enumerate(g.link_index):
        rho[li] = max(rho[li], float(ext[k] + g.radii[k]))
    if held_size is not None and T_tcp_part is not None:
        h = 0.5 * np.asarray(held_size, dtype=float)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        T_fp = robot.tool.T_flange_tcp @ T_tcp_part
        pts = corners * h @ T_fp[:3, :3].T + T_fp[:3, 3]
        rho[7] = max(rho[7], float(np.linalg.norm(pts, axis=1).max()))
    L = np.zeros(6)
    for j in range(1, 7):
        L[j - 1] = max(float(seg[j:m].sum()) + rho[m] for m in range(j, 8))
    return L


class _ArmCapsules:
    """World capsules (and held-part spheres) of one arm for a batch of configurations, for
    the exact arm-against-arm distance with a time-varying other arm."""

    def __init__(self, robot: CellRobot):
        self.robot = robot
        self.fk = BatchFK(robot.params, robot.T_world_base)
        self.held_local: np.ndarray | None = None
        self.held_radii: np.ndarray | None = None

        g = robot.geometry
        i, j = g.self_pairs[:, 0], g.self_pairs[:, 1]
        self._pi, self._pj = i, j
        self._pair_group = np.minimum(g.link_index[i], g.link_index[j])
        hang = [g.links.index("wrist_3_link"), g.links.index("tool_link")]
        self._held_caps = np.flatnonzero(~np.isin(g.link_index, hang))

    def attach(self, size: np.ndarray, T_tcp_part: np.ndarray) -> None:
        c, r = box_cover_spheres(size)
        T = self.robot.tool.T_flange_tcp @ T_tcp_part
        self.held_local = c @ T[:3, :3].T + T[:3, 3]
        self.held_radii = r

    def detach(self) -> None:
        self.held_local = self.held_radii = None

    def geometry(self, Q: np.ndarray) -> dict[str, np.ndarray]:
        poses = self.fk.link_poses(Q)
        g = self.robot.geometry
        links = poses[:, g.link_index]
        R = links[..., :3, :3]
        p = links[..., :3, 3]
        out = {
            "a": np.einsum("ncij,cj->nci", R, g.a_local) + p,
            "b": np.einsum("ncij,cj->nci", R, g.b_local) + p,
            "r": g.radii,
            "tcp": poses[:, 7] @ self.robot.tool.T_flange_tcp,
        }
        if self.held_local is not None:
            Rt, pt = poses[:, 7, :3, :3], poses[:, 7, :3, 3]
            out["h"] = np.einsum("nij,sj->nsi", Rt, self.held_local) + pt[:, None, :]
            out["hr"] = self.held_radii
        return out

    def self_groups(self, x: dict[str, np.ndarray]) -> np.ndarray:
        """Self distances (N, 8): column a is the smallest distance of the pairs whose lower
        link index is a (capsule pairs the allowed-collision matrix keeps, exactly; the held
        part, on the tool link, against the links below the wrist, by its spheres)."""
        g = self.robot.geometry
        i, j = self._pi, self._pj
        d = (segment_segment_distance(x["a"][:, i], x["b"][:, i], x["a"][:, j], x["b"][:, j])
             - g.radii[i] - g.radii[j])
        out = np.full((d.shape[0], 8), np.inf)
        for a in np.unique(self._pair_group):
            out[:, a] = d[:, self._pair_group == a].min(axis=1)
        if "h" in x:
            k = self._held_caps
            dh = point_segment_distance(
                x["h"][:, :, None], x["a"][:, k][:, None], x["b"][:, k][:, None]
            ) - x["hr"][None, :, None] - g.radii[k][None, None, :]
            dh = dh.min(axis=1)
            for a in np.unique(g.link_index[k]):
                out[:, a] = np.minimum(out[:, a], dh[:, g.link_index[k] == a].min(axis=1))
        return out


def motion_needs(
    dq: np.ndarray, L: np.ndarray, dq_other: np.ndarray | None = None,
    L_other: np.ndarray | None = None,
) -> np.ndarray:
    """What d_0 + d_1 must exceed on a joint-space segment (10,), for the terms
    [env, robot, self_0 .. self_7] (self_a: pairs whose lower link index is a): the largest
    motion of any point relative to what it is measured against. Joint i moves link i and
    everything beyond it, so relative to link a only joints a+1.. count."""
    m = np.abs(np.asarray(dq, dtype=float)) * L
    delta = float(m.sum())
    delta_o = 0.0 if dq_other is None or L_other is None else float(np.abs(dq_other) @ L_other)
    tail = np.concatenate([np.cumsum(m[::-1])[::-1], [0.0, 0.0]])
    return np.concatenate([[delta, delta + delta_o], tail])


def _robot_distance(x: dict[str, np.ndarray], y: dict[str, np.ndarray]) -> np.ndarray:
    """Row-wise arm-against-arm distance (N,) of two batches of equal length: capsules
    exactly, a held part by its covering spheres (a lower bound)."""
    d = segment_segment_distance(
        x["a"][:, :, None], x["b"][:, :, None], y["a"][:, None], y["b"][:, None]
    )
    out = (d - x["r"][None, :, None] - y["r"][None, None, :]).min(axis=(1, 2))
    for u, v in ((x, y), (y, x)):
        if "h" in u:
            dh = point_segment_distance(u["h"][:, :, None], v["a"][:, None], v["b"][:, None])
            out = np.minimum(
                out, (dh - u["hr"][None, :, None] - v["r"][None, None, :]).min(axis=(1, 2))
            )
    return out
