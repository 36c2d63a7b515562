"""The messages of the MCAP replay, topic by topic, from a recording (`build_messages`; topics
and why each is a complete snapshot: `takeapart.experiments.replay_mcap`).
"""

from __future__ import annotations

import json
import math

import numpy as np

from takeapart.experiments.replay_mcap_pieces import (
    DELETE_ALL,
    LINE_LIST,
    MAP_COLOR,
    NEAR_COLOR,
    NEAR_KINDS,
    NEAR_LIFETIME_S,
    SCENE_REFRESH_S,
    WORLD,
    _array_of,
    _bodies,
    _capsule,
    _cube,
    _entity,
    _fade,
    _level,
    _line,
    _need,
    _ns,
    _robots,
    _sphere,
    _stamp,
    _times,
    _transform,
    _xyz,
)

try:  # the JSON-only file needs none of ROS; take the names from the project where it has them
    from takeapart.robots.ur_params import JOINT_NAMES
except ImportError:  # pragma: no cover
    JOINT_NAMES = (
        "shoulder_pan_joint",
        "shoulder_lift_joint",
        "elbow_joint",
        "wrist_1_joint",
        "wrist_2_joint",
        "wrist_3_joint",
    )


# ---------------------------------------------------------------------------------------------
# the messages
# ---------------------------------------------------------------------------------------------
class _Messages:
    """Messages encoded at once (an error surfaces before any file exists), in call order."""

    def __init__(self) -> None:
        self.items: list[tuple[int, int, str, bytes]] = []
        self.topics: dict[str, str] = {}  # topic -> schema name, in registration order

    def topic(self, topic: str, schema: str) -> None:
        self.topics.setdefault(topic, schema)

    def add(self, topic: str, ns: int, msg: dict) -> None:
        try:
            data = json.dumps(msg, separators=(",", ":"), allow_nan=False).encode()
        except (TypeError, ValueError) as e:
            raise ValueError(f"a {topic} message at {ns} ns cannot be JSON-encoded: {e}") from e
        self.items.append((ns, len(self.items), topic, data))

    def sorted(self) -> list[tuple[int, int, str, bytes]]:
        return sorted(self.items, key=lambda m: (m[0], m[1]))


def _scene_entities(ns: int, robots, static, parts, obstacles) -> list[dict]:
    ents = []
    for i, b in enumerate(static):
        name = str(_need(b, "name", f"recording 'static'[{i}]"))
        p7 = _array_of(_need(b, "pose", f"static {name!r}"), (7,), f"static {name!r} 'pose'")
        size = _array_of(_need(b, "size", f"static {name!r}"), (3,), f"static {name!r} 'size'")
        ents.append(
            _entity(
                ns,
                WORLD,
                f"static/{name}",
                metadata={"name": name},
                cubes=[_cube(p7, size, b.get("color"))],
            )
        )
    for r in robots:
        color = r.get("color")
        by_link: dict[int, tuple[list, list]] = {}
        for k, s in enumerate(r.get("shapes") or []):
            where = f"robot {r['name']!r} 'shapes'[{k}]"
            li = int(_need(s, "link", where))
            if not 0 <= li < len(r["links"]):
                raise ValueError(f"{where} names link {li}, which the robot lacks")
            cyl, sph = _capsule(
                _need(s, "a", where), _need(s, "b", where), float(_need(s, "r", where)), color
            )
            c, sp = by_link.setdefault(li, ([], []))
            c.extend(cyl)
            sp.extend(sph)
        for li in sorted(by_link):
            frame = f"{r['name']}/{r['links'][li]}"
            cyl, sph = by_link[li]
            ents.append(
                _entity(
                    ns,
                    frame,
                    frame,
                    frame_locked=True,
                    metadata={"robot": r["name"], "link": r["links"][li]},
                    cylinders=cyl,
                    spheres=sph,
                )
            )
    for p in parts:
        frame = f"part/{p['id']}"
        ents.append(
            _entity(
                ns,
                frame,
                frame,
                frame_locked=True,
                metadata={"id": p["id"], "label": p.get("label", "")},
                cubes=[_cube(None, p["size"], p.get("color"))],
            )
        )
    for o in obstacles:
        frame = f"obstacle/{o['name']}"
        ents.append(
            _entity(
                ns,
                frame,
                frame,
                frame_locked=True,
                metadata={"name": o["name"]},
                cubes=[_cube(None, o["size"], o.get("color"))],
            )
        )
    return ents


def joint_states_topic(robot: str) -> str:
    return f"/{robot}/joint_states"


def _add_tf_and_joints(out: _Messages, t: np.ndarray, robots, parts, obstacles) -> None:
    out.topic("/tf", "foxglove.FrameTransforms")
    for r in robots:
        out.topic(joint_states_topic(r["name"]), "takeapart.JointState")
    vel = {
        r["name"]: (np.gradient(r["q"], t, axis=0) if len(t) > 1 else np.zeros_like(r["q"]))
        for r in robots
    }
    for i, ti in enumerate(t):
        ns = _ns(ti)
        tfs = []
        for r in robots:
            name, P = r["name"], r["poses"][i]
            tfs += [_transform(ns, f"{name}/{link}", P[k]) for k, link in enumerate(r["links"])]
            tfs.append(_transform(ns, f"{name}/tcp", [*r["tcp"][i], *P[-1][3:7]]))
        tfs += [_transform(ns, f"part/{p['id']}", p["poses"][i]) for p in parts]
        tfs += [_transform(ns, f"obstacle/{o['name']}", o["poses"][i]) for o in obstacles]
        out.add("/tf", ns, {"transforms": tfs})
        for r in robots:
            out.add(
                joint_states_topic(r["name"]),
                ns,
                {
                    "header": {
                        "stamp": _stamp(ns, "nanosec"),
                        "frame_id": f"{r['name']}/{r['links'][0]}",
                    },
                    "name": list(JOINT_NAMES),
                    "position": [float(x) for x in r["q"][i]],
                    "velocity": [round(float(x), 6) for x in vel[r["name"]][i]],
                    "effort": [],
                },
            )


def _add_scene(out: _Messages, t, robots, rec, parts, obstacles) -> None:
    out.topic("/scene", "foxglove.SceneUpdate")
    static = rec.get("static") or []
    last = -math.inf
    for ti in t:
        if ti - last >= SCENE_REFRESH_S - 1e-9:
            last = ti
            ns = _ns(ti)
            ents = _scene_entities(ns, robots, static, parts, obstacles)
            out.add("/scene", ns, {"deletions": [], "entities": ents})


def _add_map(out: _Messages, rec: dict, voxel: float) -> None:
    out.topic("/map", "foxglove.SceneUpdate")
    for i, m in enumerate(rec.get("maps") or []):
        where = f"recording 'maps'[{i}]"
        ns = _ns(_need(m, "t", where))
        centers = _need(m, "centers", where)
        centers = (
            _array_of(centers, (None, 3), f"{where} 'centers'")
            if len(centers)
            else np.zeros((0, 3))
        )
        cubes = [_cube([*c, 0.0, 0.0, 0.0, 1.0], (voxel, voxel, voxel), MAP_COLOR) for c in centers]
        ent = _entity(
            ns, WORLD, "occupancy", metadata={"voxels": len(cubes), "voxel_m": voxel}, cubes=cubes
        )
        out.add("/map", ns, {"deletions": [], "entities": [ent]})


def _add_paths(out: _Messages, rec: dict, colors: dict[str, list], t_last: float) -> None:
    """At each motion's start (planned) and end (executed), the current snapshot: for every
    robot the planned polylines of its latest started motion, and its executed polyline once
    that motion has ended. Older motions' lines are deleted."""
    out.topic("/paths", "foxglove.SceneUpdate")
    paths = []
    for i, p in enumerate(rec.get("paths") or []):
        where = f"recording 'paths'[{i}]"
        robot = str(_need(p, "robot", where))
        t0 = float(_need(p, "t_start", where))
        t1 = p.get("t_end")
        t1 = max(t0, t_last) if t1 is None else float(t1)
        planned = [np.asarray(k, float).reshape(-1, 3) for k in (p.get("planned") or [])]
        executed = np.asarray(p.get("executed") or [], float).reshape(-1, 3)
        paths.append((i, robot, t0, t1, planned, executed, p))
    times = sorted({_ns(x[2]) for x in paths} | {_ns(x[3]) for x in paths})
    for ns in times:
        ents = []
        latest: dict[str, tuple] = {}
        for x in paths:
            if _ns(x[2]) <= ns:
                latest[x[1]] = x  # paths are in start order
        for robot, (i, _, t0, t1, planned, executed, p) in latest.items():
            color = colors.get(robot)
            meta = {
                "motion": i,
                "robot": robot,
                "label": p.get("label", ""),
                "stage": p.get("stage", ""),
                "status": p.get("status", ""),
                "reason": p.get("reason", ""),
                "t_start": t0,
                "t_end": p.get("t_end"),
                "plans": len(planned),
            }
            lines = [
                _line(
                    k,
                    _fade(color, 0.9 if j == len(planned) - 1 else 0.3),
                    0.006 if j == len(planned) - 1 else 0.003,
                )
                for j, k in enumerate(planned)
                if len(k) >= 2
            ]
            ents.append(_entity(ns, WORLD, f"{robot}/planned", metadata=meta, lines=lines))
            if _ns(t1) <= ns and len(executed) >= 2:
                ents.append(
                    _entity(
                        ns,
                        WORLD,
                        f"{robot}/executed",
                        metadata=meta,
                        lines=[_line(executed, _fade(color, 1.0), 0.01)],
                    )
                )
        out.add(
            "/paths",
            ns,
            {
                "deletions": [{"timestamp": _stamp(ns), "type": DELETE_ALL, "id": ""}],
                "entities": ents,
            },
        )


def _add_events(out: _Messages, rec: dict) -> None:
    out.topic("/events", "foxglove.Log")
    out.topic("/near_collisions", "foxglove.SceneUpdate")
    life = _ns(NEAR_LIFETIME_S)
    for i, e in enumerate(rec.get("events") or []):
        where = f"recording 'events'[{i}]"
        ns = _ns(_need(e, "t", where))
        kind = str(_need(e, "kind", where))
        robot = str(e.get("robot") or "")
        detail = str(e.get("detail") or "")
        out.add(
            "/events",
            ns,
            {
                "timestamp": _stamp(ns),
                "level": _level(kind),
                "message": f"{kind}: {detail}" if detail else kind,
                "name": robot,
                "file": "",
                "line": 0,
            },
        )
        if kind not in NEAR_KINDS:
            continue
        spheres, pts, meta = [], [], {"kind": kind, "robot": robot, "detail": detail}
        for k, pr in enumerate(e.get("pairs") or []):
            pw = f"{where} 'pairs'[{k}]"
            pa = _array_of(_need(pr, "pa", pw), (3,), f"{pw} 'pa'")
            pb = _array_of(_need(pr, "pb", pw), (3,), f"{pw} 'pb'")
            spheres += [_sphere(pa, 0.03, NEAR_COLOR), _sphere(pb, 0.03, NEAR_COLOR)]
            pts += [pa, pb]
            meta[f"pair{k}"] = f"{pr.get('a', '')} - {pr.get('b', '')}: d={pr.get('d', '')}"
        lines = [_line(pts, NEAR_COLOR, 0.004, LINE_LIST)] if pts else []
        ent = _entity(
            ns,
            WORLD,
            f"near/{robot}/{i}",
            lifetime_ns=life,
            metadata=meta,
            spheres=spheres,
            lines=lines,
        )
        out.add("/near_collisions", ns, {"deletions": [], "entities": [ent]})


def _add_detections(out: _Messages, rec: dict) -> None:
    out.topic("/detections", "takeapart.Detections")
    groups: dict[tuple[int, str], list[dict]] = {}
    for i, d in enumerate(rec.get("detections") or []):
        where = f"recording 'detections'[{i}]"
        key = (_ns(_need(d, "t", where)), str(d.get("camera") or ""))
        ext = d.get("extent")
        groups.setdefault(key, []).append(
            {
                "label": str(_need(d, "label", where)),
                "score": float(d.get("score", 1.0)),
                "position": _xyz(
                    _array_of(_need(d, "position", where), (3,), f"{where} 'position'")
                ),
                "extent": None
                if ext is None
                else [float(x) for x in _array_of(ext, (3,), f"{where} 'extent'")],
            }
        )
    for (ns, camera), dets in groups.items():
        out.add("/detections", ns, {"timestamp": _stamp(ns), "camera": camera, "detections": dets})


def _add_tasks(out: _Messages, rec: dict) -> None:
    out.topic("/tasks", "takeapart.TaskStates")
    for i, s in enumerate(rec.get("tasks") or []):
        where = f"recording 'tasks'[{i}]"
        ns = _ns(_need(s, "t", where))
        states = _need(s, "states", where)
        if not isinstance(states, dict):
            raise ValueError(f"{where} 'states' must map component id -> state")
        out.add(
            "/tasks",
            ns,
            {
                "timestamp": _stamp(ns),
                "states": [{"id": str(k), "state": str(v)} for k, v in states.items()],
            },
        )


def build_messages(recording: dict) -> _Messages:
    """Every message of `write_mcap`, validated and encoded; ValueError naming a bad field."""
    if not isinstance(recording, dict):
        raise ValueError(f"a recording must be a dict, not {type(recording).__name__}")
    t = _times(recording)
    n = len(t)
    robots = _robots(recording, n)
    parts = _bodies(recording, "parts", "id", n)
    obstacles = _bodies(recording, "obstacles", "name", n)
    meta = recording.get("meta") or {}
    voxel = float(meta.get("voxel_m") or 0.03)
    out = _Messages()
    _add_tf_and_joints(out, t, robots, parts, obstacles)
    _add_scene(out, t, robots, recording, parts, obstacles)
    _add_map(out, recording, voxel)
    _add_paths(out, recording, {r["name"]: r.get("color") for r in robots}, float(t[-1]))
    _add_events(out, recording)
    _add_detections(out, recording)
    _add_tasks(out, recording)
    return out


def _metadata(recording: dict) -> dict[str, str]:
    meta = {"format": str(recording.get("format", ""))}
    for k, v in (recording.get("meta") or {}).items():
        meta[str(k)] = v if isinstance(v, str) else json.dumps(v, default=str)
    return meta
