"""What a run did, sampled on the simulated clock: the one source of replays (HTML, MCAP) and
of the trajectory metrics that need more than the per-object table.

A `Recorder` rides on a `ReactiveExecutor` (a step hook) and samples, at `rate_hz` of
simulated time, every robot's joint state, the pose of every component and scripted obstacle,
and every `map_every_s` the occupancy map's occupied voxel centres. The loop adds task events,
detections and task states. `Recorder.to_dict()` gives the recording, plain JSON types only:

    format      "takeapart.recording/1"
    meta        planner, seed, case, epsilon_m, voxel_m, rate_hz, makespan_s
    t           (N,) frame times, s
    robots      each: name, tool, color (rgba), links (8 names), shapes (capsules in link
                frames: link index, a, b, r), q (N x 6), poses (N x 8 x 7: x y z qx qy qz qw
                of each link in the world), tcp (N x 3)
    static      each: name, size, pose (7), color
    parts       each: id, label, size, color, poses (N x 7)
    obstacles   each: name, size, color, poses (N x 7)
    maps        each: t, centers (M x 3)  (voxel edge meta.voxel_m)
    paths       one per motion: robot, label, stage, t_start, t_end, status, reason,
                planned (list of K x 3 TCP polylines, one per plan or replan),
                executed (M x 3 TCP polyline, every executed sample)
    events      each: t, robot, kind, detail, pairs (each a, b, d, pa, pb: the near pair's
                points, for near_collision and stop); kinds: task_start, task_end,
                task_failed, plan, replan, plan_failed, near_collision, stop, yield, retreat,
                avoid_timeout, done, failed
    detections  each: t, camera, label, score, position (3), extent (3 or null)
    tasks       each: t, states (component id -> pending | in_progress | completed | failed)

Quaternions are (x, y, z, w), the order of three.js and of Foxglove's messages.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from takeapart.robots.batch_fk import BatchFK
from takeapart.robots.geometry import ArmGeometry
from takeapart.robots.urdf import chain_links
from takeapart.world.transforms import quaternion_xyzw

FORMAT = "takeapart.recording/1"
ROBOT_COLORS = ((0.20, 0.45, 0.85, 1.0), (0.90, 0.45, 0.15, 1.0), (0.3, 0.7, 0.3, 1.0))


def pose7(T: np.ndarray) -> list[float]:
    T = np.asarray(T, float)
    return [*T[:3, 3].tolist(), *quaternion_xyzw(T[:3, :3]).tolist()]


def poses7(Ts: np.ndarray) -> np.ndarray:
    """(..., 4, 4) -> (..., 7) position + quaternion (x, y, z, w)."""
    Ts = np.asarray(Ts, float)
    flat = Ts.reshape(-1, 4, 4)
    out = np.empty((len(flat), 7))
    out[:, :3] = flat[:, :3, 3]
    for i, T in enumerate(flat):
        out[i, 3:] = quaternion_xyzw(T[:3, :3])
    return out.reshape(*Ts.shape[:-2], 7)


def _r(a, nd: int = 4):
    return np.round(np.asarray(a, float), nd).tolist()


@dataclass
class Recorder:
    """Samples an executor's world for a replay (see the module docstring)."""

    executor: object
    world: object = None  # the simulated runtime (`SimRuntime`): parts and obstacles
    rate_hz: float = 25.0
    map_every_s: float = 1.0
    meta: dict = field(default_factory=dict)
    t: list = field(default_factory=list)
    q: dict = field(default_factory=dict)
    part_poses: dict = field(default_factory=dict)
    obstacle_poses: dict = field(default_factory=dict)
    maps: list = field(default_factory=list)
    task_events: list = field(default_factory=list)
    detections: list = field(default_factory=list)
    tasks: list = field(default_factory=list)

    def __post_init__(self) -> None:
        ex = self.executor
        self._next = ex.t
        self._next_map = ex.t
        self.q = {name: [] for name in ex.robots}
        self.part_poses = {c.id: [] for c in ex.cell.components}
        ex.step_hooks.append(self.sample)
        self.sample(ex)

    # -- sampling -----------------------------------------------------------------------------
    def sample(self, ex=None) -> None:
        ex = ex if ex is not None else self.executor
        if ex.t + 1e-9 < self._next:
            return
        self._next = ex.t + 1.0 / self.rate_hz
        self.t.append(float(ex.t))
        for name, rt in ex.robots.items():
            self.q[name].append(rt.controller.q.copy())
        for cid in self.part_poses:
            self.part_poses[cid].append(pose7(self.world.sim.body_pose(cid)))
        for ob in self.world.obstacles:
            seq = self.obstacle_poses.setdefault(ob.box.name, [None] * (len(self.t) - 1))
            seq.append(pose7(ob.pose_at(ex.t)))
        for seq in self.obstacle_poses.values():
            while len(seq) < len(self.t):
                seq.append(seq[-1])
        if ex.t + 1e-9 >= self._next_map:
            self._next_map = ex.t + self.map_every_s
            self.maps.append({"t": float(ex.t), "centers": _r(ex.wmap.occupied_centers(), 3)})

    def event(self, robot: str, kind: str, detail: str = "") -> None:
        self.task_events.append(
            {"t": float(self.executor.t), "robot": robot, "kind": kind, "detail": detail}
        )

    def add_detections(self, dets) -> None:
        t = float(self.executor.t)
        for d in dets:
            self.detections.append(
                {
                    "t": t,
                    "camera": getattr(d, "camera", ""),
                    "label": d.label,
                    "score": float(d.score),
                    "position": _r(d.position),
                    "extent": None if d.extent is None else _r(d.extent),
                }
            )

    def add_task_states(self, states: dict) -> None:
        self.tasks.append(
            {
                "t": float(self.executor.t),
                "states": {k: getattr(v, "value", str(v)) for k, v in states.items()},
            }
        )

    # -- the recording ------------------------------------------------------------------------
    def to_dict(self) -> dict:
        ex = self.executor
        cell = ex.cell
        links = list(chain_links())
        robots = []
        tcp_of: dict[str, BatchFK] = {}
        for i, r in enumerate(cell.robots):
            Q = np.asarray(self.q[r.name], float).reshape(-1, 6)
            fk = BatchFK(r.params, r.T_world_base)
            tcp_of[r.name] = fk
            L = fk.link_poses(Q)  # (N, 8, 4, 4)
            P = L[:, 7] @ r.tool.T_flange_tcp
            geo = ArmGeometry(r.params, r.tool)
            shapes = [
                {"link": int(li), "a": _r(a), "b": _r(b), "r": round(float(rad), 4)}
                for li, a, b, rad in zip(
                    geo.link_index, geo.a_local, geo.b_local, geo.radii, strict=True
                )
            ]
            robots.append(
                {
                    "name": r.name,
                    "tool": r.tool.name,
                    "color": list(ROBOT_COLORS[i % len(ROBOT_COLORS)]),
                    "links": links,
                    "shapes": shapes,
                    "q": _r(Q),
                    "poses": _r(poses7(L)),
                    "tcp": _r(P[:, :3, 3]),
                }
            )
        static = [
            {
                "name": b.name,
                "size": _r(b.size),
                "pose": _r(pose7(b.T_world_box)),
                "color": list(b.color),
            }
            for b in cell.static
        ]
        parts = [
            {
                "id": c.id,
                "label": c.label,
                "size": _r(c.size),
                "color": list(c.color),
                "poses": _r(self.part_poses[c.id]),
            }
            for c in cell.components
        ]
        obstacles = []
        for ob in self.world.obstacles:
            seq = self.obstacle_poses.get(ob.box.name, [])
            first = next((p for p in seq if p is not None), pose7(ob.pose_at(0.0)))
            seq = [first if p is None else p for p in seq]
            obstacles.append(
                {
                    "name": ob.box.name,
                    "size": _r(ob.box.size),
                    "color": list(ob.box.color),
                    "poses": _r(seq),
                }
            )
        paths = []
        for m in ex.records:
            r = cell.robot(m.robot)
            fk = tcp_of[m.robot]

            def tcp(Q, fk=fk, r=r):
                Q = np.asarray(Q, float).reshape(-1, 6)
                if len(Q) == 0:
                    return []
                return _r((fk.link_poses(Q)[:, 7] @ r.tool.T_flange_tcp)[:, :3, 3])

            executed = np.asarray(m.q_path, float).reshape(-1, 6)[::5]
            if len(m.q_path) and (len(m.q_path) - 1) % 5:
                executed = np.vstack([executed, m.q_path[-1]])
            paths.append(
                {
                    "robot": m.robot,
                    "label": m.label,
                    "stage": m.stage,
                    "t_start": float(m.t_start),
                    "t_end": None if m.t_end is None else float(m.t_end),
                    "status": m.status,
                    "reason": m.reason,
                    "planned": [tcp(p) for p in m.planned_paths],
                    "executed": tcp(executed),
                }
            )
        return {
            "format": FORMAT,
            "meta": {
                "epsilon_m": float(ex.robots[cell.robots[0].name].monitor.epsilon),
                "voxel_m": float(ex.wmap.resolution),
                "rate_hz": self.rate_hz,
                "makespan_s": float(ex.t),
                **self.meta,
            },
            "t": _r(self.t, 3),
            "robots": robots,
            "static": static,
            "parts": parts,
            "obstacles": obstacles,
            "maps": self.maps,
            "paths": paths,
            "events": self._events(),
            "detections": self.detections,
            "tasks": self.tasks,
        }

    def _events(self) -> list[dict]:
        ex = self.executor
        flagged: dict[tuple[str, float], tuple] = {}
        for e in ex.events:
            flagged.setdefault((e.robot, round(e.t, 6)), e.pairs)
        out = list(self.task_events)
        for t, robot, kind, detail in ex.log:
            ev = {"t": float(t), "robot": robot, "kind": kind, "detail": detail}
            if kind in ("near_collision", "stop"):
                ev["pairs"] = [
                    {"a": a, "b": b, "d": round(float(d), 4), "pa": _r(pa), "pb": _r(pb)}
                    for a, b, d, pa, pb in flagged.get((robot, round(t, 6)), ())
                ]
            out.append(ev)
        out.sort(key=lambda e: e["t"])
        return out
