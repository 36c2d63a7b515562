"""A recorded run (`takeapart.experiments.recording`) as an MCAP file for Foxglove.

`write_mcap(path, recording)` writes one MCAP file whose messages are JSON with JSON-Schema
schemas (`message_encoding="json"`, schema `encoding="jsonschema"`), named after Foxglove's
own schemas where one fits, so that Foxglove's 3D, Plot, Log and Raw Message panels decode
them with no set-up:

    /tf                   foxglove.FrameTransforms   every frame: world -> {robot}/{link} (8),
                                                     {robot}/tcp, part/{id}, obstacle/{name}
    /{robot}/joint_states takeapart.JointState       every frame (the fields of ROS 2's
                                                     sensor_msgs/msg/JointState)
    /scene                foxglove.SceneUpdate       the static boxes (world), every robot's
                                                     collision capsules (in its link frames),
                                                     the parts and obstacles (in their own
                                                     frames, moved by /tf); the whole scene at
                                                     the first frame and again every second
    /map                  foxglove.SceneUpdate       the occupancy map's voxels, per snapshot
    /paths                foxglove.SceneUpdate       each robot's current motion: its planned
                                                     TCP polylines (from t_start) and the
                                                     executed one (from t_end)
    /near_collisions      foxglove.SceneUpdate       the near pairs of each near_collision or
                                                     stop event, shown for 0.5 s
    /events               foxglove.Log               every event
    /detections           takeapart.Detections       per (t, camera)
    /tasks                takeapart.TaskStates       per task-state snapshot

Why JSON and JSON Schema: it needs no ROS install and no generated code, Foxglove decodes
it natively, and the schemas are readable text in the file. Why every /scene, /paths and
/map message is a complete snapshot: after a seek Foxglove restores each topic from its
last message before the new time only, so a message that relied on an earlier one would
leave the view half empty.

ROS 2: rosbag2's MCAP storage plugin opens such a file, so `ros2 bag info` lists its topics,
but `ros2 bag play` cannot publish JSON-encoded messages (it hands the stored bytes to the
RMW, which expects CDR, and rosbag2 has no JSON converter; its readers also refuse a bag
whose topics mix serialization formats, so CDR topics in this file would not help). For ROS 2
tools, `write_ros2_mcap` writes a
second, CDR-only file (profile "ros2") with `/tf` (tf2_msgs/msg/TFMessage) and
`/{robot}/joint_states` (sensor_msgs/msg/JointState), encoded by the `mcap-ros2-support`
package from message definitions given as text: it needs no ROS install either.

Times: every message's log and publish time is round(t * 1e9) ns of simulated time, and
messages are written in log-time order (stable among equal times). The recording's meta
is written as the MCAP metadata record "takeapart". The file is written to a temporary file
in the same folder and moved into place, so that an error never leaves a partial file.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable

import numpy as np
from mcap.writer import CompressionType, Writer

from takeapart.fileio import atomic_open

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

WORLD = "world"
SCENE_REFRESH_S = 1.0
NEAR_LIFETIME_S = 0.5
METADATA_NAME = "takeapart"

# Log levels of foxglove.Log
DEBUG, INFO, WARNING, ERROR, FATAL = 1, 2, 3, 4, 5
WARNING_KINDS = frozenset({"near_collision", "yield", "replan", "plan_failed", "avoid_timeout"})
ERROR_KINDS = frozenset({"stop", "failed", "task_failed"})
NEAR_KINDS = ("near_collision", "stop")

LINE_STRIP, LINE_LOOP, LINE_LIST = 0, 1, 2
DELETE_MATCHING_ID, DELETE_ALL = 0, 1

NEAR_COLOR = (1.0, 0.0, 0.0, 1.0)
MAP_COLOR = (0.35, 0.55, 0.95, 0.55)


def _compression() -> CompressionType:
    """zstd where the mcap install can compress with it, else lz4, else none."""
    import mcap.writer as mw

    if getattr(mw, "zstandard", None) is not None:
        return CompressionType.ZSTD
    if getattr(mw, "lz4", None) is not None:
        return CompressionType.LZ4
    return CompressionType.NONE


# ---------------------------------------------------------------------------------------------
# JSON schemas (written out in full; Foxglove's titles and fields)
# ---------------------------------------------------------------------------------------------
def _num(desc: str) -> dict:
    return {"type": "number", "description": desc}


def _str(desc: str) -> dict:
    return {"type": "string", "description": desc}


def _time(desc: str, nsec: str = "nsec", title: str = "time") -> dict:
    return {
        "type": "object",
        "title": title,
        "description": desc,
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            nsec: {"type": "integer", "minimum": 0, "maximum": 999_999_999},
        },
        "required": ["sec", nsec],
    }


def _duration(desc: str) -> dict:
    return {
        "type": "object",
        "title": "duration",
        "description": desc,
        "properties": {
            "sec": {"type": "integer"},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
        },
        "required": ["sec", "nsec"],
    }


def _vec3(desc: str, title: str = "foxglove.Vector3") -> dict:
    return {
        "title": title,
        "description": desc,
        "type": "object",
        "properties": {k: _num(f"{k} coordinate length") for k in "xyz"},
        "required": ["x", "y", "z"],
    }


def _quat(desc: str) -> dict:
    return {
        "title": "foxglove.Quaternion",
        "description": desc,
        "type": "object",
        "properties": {k: _num(f"{k} value") for k in "xyzw"},
        "required": ["x", "y", "z", "w"],
    }


def _pose(desc: str) -> dict:
    return {
        "title": "foxglove.Pose",
        "description": desc,
        "type": "object",
        "properties": {
            "position": _vec3("Point denoting position in 3D space"),
            "orientation": _quat("Quaternion denoting orientation in 3D space"),
        },
        "required": ["position", "orientation"],
    }


def _color(desc: str) -> dict:
    return {
        "title": "foxglove.Color",
        "description": desc,
        "type": "object",
        "properties": {
            "r": _num("Red value between 0 and 1"),
            "g": _num("Green value between 0 and 1"),
            "b": _num("Blue value between 0 and 1"),
            "a": _num("Alpha value between 0 and 1"),
        },
        "required": ["r", "g", "b", "a"],
    }


def _array(items: dict, desc: str) -> dict:
    return {"type": "array", "items": items, "description": desc}


def _obj(title: str, desc: str, properties: dict, required: Iterable[str] | None = None) -> dict:
    return {
        "title": title,
        "description": desc,
        "type": "object",
        "properties": properties,
        "required": list(properties if required is None else required),
    }


def _enum(title: str, desc: str, values: dict[str, int]) -> dict:
    return {
        "title": title,
        "description": desc,
        "oneOf": [{"title": k, "const": v} for k, v in values.items()],
    }


def _point3() -> dict:
    return _vec3("Point in 3D space", title="foxglove.Point3")


def _scene_entity_schema() -> dict:
    arrow = _obj(
        "foxglove.ArrowPrimitive",
        "A primitive representing an arrow",
        {
            "pose": _pose("Position of the arrow's tail and orientation of the arrow"),
            "shaft_length": _num("Length of the arrow shaft"),
            "shaft_diameter": _num("Diameter of the arrow shaft"),
            "head_length": _num("Length of the arrow head"),
            "head_diameter": _num("Diameter of the arrow head"),
            "color": _color("Color of the arrow"),
        },
    )
    cube = _obj(
        "foxglove.CubePrimitive",
        "A primitive representing a cube or rectangular prism",
        {
            "pose": _pose("Position of the center of the cube and orientation of the cube"),
            "size": _vec3("Size of the cube along each axis"),
            "color": _color("Color of the cube"),
        },
    )
    sphere = _obj(
        "foxglove.SpherePrimitive",
        "A primitive representing a sphere or ellipsoid",
        {
            "pose": _pose("Position of the center of the sphere and orientation of the sphere"),
            "size": _vec3("Size (diameter) of the sphere along each axis"),
            "color": _color("Color of the sphere"),
        },
    )
    cylinder = _obj(
        "foxglove.CylinderPrimitive",
        "A primitive representing a cylinder, elliptic cylinder, or truncated cone",
        {
            "pose": _pose(
                "Position of the center of the cylinder and orientation of the "
                "cylinder. The flat face(s) are perpendicular to the z-axis."
            ),
            "size": _vec3("Size of the cylinder's bounding box"),
            "bottom_scale": _num("0-1, ratio of the diameter of the cylinder's bottom face"),
            "top_scale": _num("0-1, ratio of the diameter of the cylinder's top face"),
            "color": _color("Color of the cylinder"),
        },
    )
    line = _obj(
        "foxglove.LinePrimitive",
        "A primitive representing a series of points connected by lines",
        {
            "type": _enum(
                "foxglove.LineType",
                "Drawing primitive to use for lines",
                {"LINE_STRIP": LINE_STRIP, "LINE_LOOP": LINE_LOOP, "LINE_LIST": LINE_LIST},
            ),
            "pose": _pose("Origin of lines relative to reference frame"),
            "thickness": _num("Line thickness"),
            "scale_invariant": {
                "type": "boolean",
                "description": "Whether the line thickness is in pixels (true) or in the "
                "scene's units (false)",
            },
            "points": _array(_point3(), "Points along the line"),
            "color": _color("Solid color to use for the whole line"),
            "colors": _array(_color("Per-point color"), "Per-point colors"),
            "indices": _array(
                {"type": "integer", "minimum": 0}, "Indices into the `points` and `colors`"
            ),
        },
    )
    triangles = _obj(
        "foxglove.TriangleListPrimitive",
        "A primitive representing a set of triangles or a surface tiled by triangles",
        {
            "pose": _pose("Origin of triangles relative to reference frame"),
            "points": _array(
                _point3(),
                "Vertices to use for triangles, interpreted as a list "
                "of triples (0-1-2, 3-4-5, ...)",
            ),
            "color": _color("Solid color to use for the whole shape"),
            "colors": _array(_color("Per-vertex color"), "Per-vertex colors"),
            "indices": _array({"type": "integer", "minimum": 0}, "Indices into the `points`"),
        },
    )
    text = _obj(
        "foxglove.TextPrimitive",
        "A primitive representing a text label",
        {
            "pose": _pose("Position of the center of the text box and orientation of the text"),
            "billboard": {
                "type": "boolean",
                "description": "Whether the text always faces the camera",
            },
            "font_size": _num("Font size (height of one line of text)"),
            "scale_invariant": {
                "type": "boolean",
                "description": "Whether the font size is in pixels (true)",
            },
            "color": _color("Color of the text"),
            "text": _str("Text"),
        },
    )
    model = _obj(
        "foxglove.ModelPrimitive",
        "A primitive representing a 3D model file loaded from an external URL or embedded data",
        {
            "pose": _pose("Origin of model relative to reference frame"),
            "scale": _vec3("Scale factor to apply to the model along each axis"),
            "color": _color("Solid color to use for the whole model"),
            "override_color": {
                "type": "boolean",
                "description": "Whether to use the color instead of the model's",
            },
            "url": _str("URL pointing to model file"),
            "media_type": _str("MIME type of embedded model"),
            "data": {
                "type": "string",
                "contentEncoding": "base64",
                "description": "Embedded model",
            },
        },
    )
    kv = _obj(
        "foxglove.KeyValuePair",
        "A key with its associated value",
        {"key": _str("Key"), "value": _str("Value")},
    )
    return _obj(
        "foxglove.SceneEntity",
        "A visual element in a 3D scene. An entity may be composed of multiple primitives "
        "which all share the same frame of reference.",
        {
            "timestamp": _time("Timestamp of the entity"),
            "frame_id": _str("Frame of reference"),
            "id": _str(
                "Identifier for the entity. A entity will replace any prior entity on "
                "the same topic with the same `id`."
            ),
            "lifetime": _duration(
                "Length of time (relative to `timestamp`) after which the "
                "entity should be automatically removed. Zero value "
                "indicates the entity should remain visible until it is "
                "replaced or deleted."
            ),
            "frame_locked": {
                "type": "boolean",
                "description": "Whether the entity follows the frame in `frame_id`",
            },
            "metadata": _array(kv, "Additional user-provided metadata; keys unique"),
            "arrows": _array(arrow, "Arrow primitives"),
            "cubes": _array(cube, "Cube primitives"),
            "spheres": _array(sphere, "Sphere primitives"),
            "cylinders": _array(cylinder, "Cylinder primitives"),
            "lines": _array(line, "Line primitives"),
            "triangles": _array(triangles, "Triangle list primitives"),
            "texts": _array(text, "Text primitives"),
            "models": _array(model, "Model primitives"),
        },
        required=("timestamp", "frame_id", "id", "lifetime", "frame_locked"),
    )


def scene_update_schema() -> dict:
    deletion = _obj(
        "foxglove.SceneEntityDeletion",
        "Command to remove previously published entities",
        {
            "timestamp": _time(
                "Timestamp of the deletion. Only matching entities earlier than "
                "this timestamp will be deleted."
            ),
            "type": _enum(
                "foxglove.SceneEntityDeletionType",
                "Type of deletion action to perform",
                {"MATCHING_ID": DELETE_MATCHING_ID, "ALL": DELETE_ALL},
            ),
            "id": _str("Identifier which must match if `type` is `MATCHING_ID`."),
        },
    )
    return {
        "title": "foxglove.SceneUpdate",
        "description": "An update to the entities displayed in a 3D scene",
        "type": "object",
        "properties": {
            "deletions": _array(deletion, "Scene entities to delete"),
            "entities": _array(_scene_entity_schema(), "Scene entities to add or replace"),
        },
        "required": ["deletions", "entities"],
    }


def frame_transforms_schema() -> dict:
    transform = _obj(
        "foxglove.FrameTransform",
        "A transform between two reference frames in 3D space",
        {
            "timestamp": _time("Timestamp of transform"),
            "parent_frame_id": _str("Name of the parent frame"),
            "child_frame_id": _str("Name of the child frame"),
            "translation": _vec3("Translation component of the transform"),
            "rotation": _quat("Rotation component of the transform"),
        },
    )
    return {
        "title": "foxglove.FrameTransforms",
        "description": "An array of FrameTransform messages",
        "type": "object",
        "properties": {"transforms": _array(transform, "Array of transforms")},
        "required": ["transforms"],
    }


def log_schema() -> dict:
    return _obj(
        "foxglove.Log",
        "A log message",
        {
            "timestamp": _time("Timestamp of log message"),
            "level": _enum(
                "foxglove.LogLevel",
                "Log level",
                {
                    "UNKNOWN": 0,
                    "DEBUG": DEBUG,
                    "INFO": INFO,
                    "WARNING": WARNING,
                    "ERROR": ERROR,
                    "FATAL": FATAL,
                },
            ),
            "message": _str("Log message"),
            "name": _str("Process or node name (here: the robot)"),
            "file": _str("Filename"),
            "line": {"type": "integer", "minimum": 0, "description": "Line number in the file"},
        },
    )


def joint_state_schema() -> dict:
    def floats(desc: str) -> dict:
        return _array({"type": "number"}, desc)

    return _obj(
        "takeapart.JointState",
        "One robot's joint state; the fields of ROS 2's sensor_msgs/msg/JointState",
        {
            "header": _obj(
                "std_msgs/msg/Header",
                "Stamp and frame",
                {
                    "stamp": _time(
                        "Simulated time of the sample",
                        nsec="nanosec",
                        title="builtin_interfaces/msg/Time",
                    ),
                    "frame_id": _str("Frame (the robot's base link)"),
                },
            ),
            "name": _array({"type": "string"}, "Joint names, base to wrist"),
            "position": floats("Joint angles, rad"),
            "velocity": floats("Joint velocities (finite differences of the samples), rad/s"),
            "effort": floats("Joint efforts (not simulated: empty)"),
        },
    )


def detections_schema() -> dict:
    det = _obj(
        "takeapart.Detection",
        "One detected instance of a component class",
        {
            "label": _str("Component class"),
            "score": _num("Detector confidence in [0, 1]"),
            "position": _vec3("Estimated position in the world frame, m"),
            "extent": {
                "type": "array",
                "items": {"type": "number"},
                "minItems": 3,
                "maxItems": 3,
                "description": "Box size x y z, m; null when the detector gives none",
            },
        },
    )
    return _obj(
        "takeapart.Detections",
        "The detections of one camera frame",
        {
            "timestamp": _time("Simulated time of the frame"),
            "camera": _str("Camera name"),
            "detections": _array(det, "Detections"),
        },
    )


def task_states_schema() -> dict:
    state = _obj(
        "takeapart.TaskState",
        "One component's disassembly state",
        {
            "id": _str("Component id"),
            "state": {
                "type": "string",
                "enum": ["pending", "in_progress", "completed", "failed"],
                "description": "pending | in_progress | completed | failed",
            },
        },
    )
    return _obj(
        "takeapart.TaskStates",
        "Every component's disassembly state at one time",
        {"timestamp": _time("Simulated time"), "states": _array(state, "States")},
    )


SCHEMAS: dict[str, Callable[[], dict]] = {
    "foxglove.FrameTransforms": frame_transforms_schema,
    "takeapart.JointState": joint_state_schema,
    "foxglove.SceneUpdate": scene_update_schema,
    "foxglove.Log": log_schema,
    "takeapart.Detections": detections_schema,
    "takeapart.TaskStates": task_states_schema,
}


# ---------------------------------------------------------------------------------------------
# validation of the recording
# ---------------------------------------------------------------------------------------------
def _need(d: dict, key: str, where: str = "recording"):
    if not isinstance(d, dict):
        raise ValueError(f"{where} must be a dict, not {type(d).__name__}")
    if key not in d or d[key] is None:
        raise ValueError(f"{where} is missing '{key}'")
    return d[key]


def _array_of(value, shape: tuple, where: str) -> np.ndarray:
    """`value` as a float array of `shape` (None: any length); ValueError naming `where`."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{where} is not a numeric array: {e}") from None
    ok = a.ndim == len(shape) and all(
        s is None or s == n for s, n in zip(shape, a.shape, strict=True)
    )
    if not ok:
        want = " x ".join("N" if s is None else str(s) for s in shape)
        raise ValueError(f"{where} has shape {a.shape}, expected ({want})")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{where} has non-finite values")
    return a


def _times(rec: dict) -> np.ndarray:
    t = _array_of(_need(rec, "t"), (None,), "recording 't'")
    if len(t) == 0:
        raise ValueError("recording 't' is empty: nothing to replay")
    if np.any(np.diff(t) <= 0):
        raise ValueError("recording 't' is not strictly increasing")
    return t


def _robots(rec: dict, n: int) -> list[dict]:
    robots = _need(rec, "robots")
    if not isinstance(robots, list) or not robots:
        raise ValueError("recording 'robots' must be a non-empty list")
    out = []
    for i, r in enumerate(robots):
        where = f"recording 'robots'[{i}]"
        name = str(_need(r, "name", where))
        where = f"robot {name!r}"
        links = [str(x) for x in _need(r, "links", where)]
        q = _array_of(_need(r, "q", where), (n, 6), f"{where} 'q'")
        poses = _array_of(_need(r, "poses", where), (n, len(links), 7), f"{where} 'poses'")
        tcp = _array_of(_need(r, "tcp", where), (n, 3), f"{where} 'tcp'")
        out.append({**r, "name": name, "links": links, "q": q, "poses": poses, "tcp": tcp})
    return out


def _bodies(rec: dict, key: str, id_key: str, n: int) -> list[dict]:
    out = []
    for i, b in enumerate(rec.get(key) or []):
        bid = str(_need(b, id_key, f"recording '{key}'[{i}]"))
        where = f"{key[:-1]} {bid!r}"
        poses = _array_of(_need(b, "poses", where), (n, 7), f"{where} 'poses'")
        size = _array_of(_need(b, "size", where), (3,), f"{where} 'size'")
        out.append({**b, id_key: bid, "poses": poses, "size": size})
    return out


# ---------------------------------------------------------------------------------------------
# message pieces
# ---------------------------------------------------------------------------------------------
def _ns(t: float) -> int:
    return round(float(t) * 1e9)


def _stamp(ns: int, nsec: str = "nsec") -> dict:
    sec, rem = divmod(int(ns), 1_000_000_000)
    return {"sec": sec, nsec: rem}


def _xyz(p) -> dict:
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def _xyzw(q) -> dict:
    return {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])}


def _pose_of(p7=None) -> dict:
    if p7 is None:
        return {"position": _xyz((0, 0, 0)), "orientation": _xyzw((0, 0, 0, 1))}
    return {"position": _xyz(p7[:3]), "orientation": _xyzw(p7[3:7])}


def _rgba(c, default=(0.6, 0.6, 0.6, 1.0)) -> dict:
    c = list(default if c is None else c) + [1.0] * 4
    return {"r": float(c[0]), "g": float(c[1]), "b": float(c[2]), "a": float(c[3])}


def _transform(ns: int, child: str, p7) -> dict:
    return {
        "timestamp": _stamp(ns),
        "parent_frame_id": WORLD,
        "child_frame_id": child,
        "translation": _xyz(p7[:3]),
        "rotation": _xyzw(p7[3:7]),
    }


def _entity(
    ns: int,
    frame_id: str,
    eid: str,
    *,
    lifetime_ns: int = 0,
    frame_locked: bool = False,
    metadata: dict | None = None,
    **primitives,
) -> dict:
    e = {
        "timestamp": _stamp(ns),
        "frame_id": frame_id,
        "id": eid,
        "lifetime": _stamp(lifetime_ns),
        "frame_locked": frame_locked,
        "metadata": [{"key": str(k), "value": str(v)} for k, v in (metadata or {}).items()],
        "arrows": [],
        "cubes": [],
        "spheres": [],
        "cylinders": [],
        "lines": [],
        "triangles": [],
        "texts": [],
        "models": [],
    }
    e.update(primitives)
    return e


def _cube(p7, size, color) -> dict:
    return {"pose": _pose_of(p7), "size": _xyz(size), "color": _rgba(color)}


def _sphere(center, diameter: float, color) -> dict:
    return {
        "pose": _pose_of([*map(float, center), 0.0, 0.0, 0.0, 1.0]),
        "size": _xyz((diameter, diameter, diameter)),
        "color": _rgba(color),
    }


def _z_to(d: np.ndarray) -> list[float]:
    """Quaternion (x, y, z, w) turning +z onto the unit vector d."""
    c = float(d[2])
    if c < -1.0 + 1e-9:
        return [1.0, 0.0, 0.0, 0.0]
    v = np.cross([0.0, 0.0, 1.0], d)
    q = np.array([v[0], v[1], v[2], 1.0 + c])
    return (q / np.linalg.norm(q)).tolist()


def _capsule(a, b, r: float, color) -> tuple[list[dict], list[dict]]:
    """A capsule as (cylinders, spheres): a cylinder from a to b and a sphere at each end."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    spheres = [_sphere(a, 2 * r, color), _sphere(b, 2 * r, color)]
    d = b - a
    length = float(np.linalg.norm(d))
    if length < 1e-9:
        return [], spheres[:1]
    mid = 0.5 * (a + b)
    cyl = {
        "pose": _pose_of([*mid.tolist(), *_z_to(d / length)]),
        "size": _xyz((2 * r, 2 * r, length)),
        "bottom_scale": 1.0,
        "top_scale": 1.0,
        "color": _rgba(color),
    }
    return [cyl], spheres


def _line(points, color, thickness: float, kind: int = LINE_STRIP) -> dict:
    return {
        "type": kind,
        "pose": _pose_of(),
        "thickness": thickness,
        "scale_invariant": False,
        "points": [_xyz(p) for p in points],
        "color": _rgba(color),
        "colors": [],
        "indices": [],
    }


def _fade(color, alpha: float) -> list[float]:
    c = list(color or (0.6, 0.6, 0.6, 1.0)) + [1.0] * 4
    return [c[0], c[1], c[2], alpha]


def _level(kind: str) -> int:
    if kind in ERROR_KINDS:
        return ERROR
    if kind in WARNING_KINDS:
        return WARNING
    return INFO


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


def write_mcap(path, recording: dict) -> dict[str, int]:
    """Write `recording` to `path` as an MCAP file (see the module docstring); returns
    {topic: message count}. A malformed recording raises ValueError naming the field, before
    anything is written."""
    msgs = build_messages(recording)
    schemas = {name: SCHEMAS[name]() for name in dict.fromkeys(msgs.topics.values())}
    items = msgs.sorted()
    counts = dict.fromkeys(msgs.topics, 0)
    for _, _, topic, _ in items:
        counts[topic] += 1
    meta = _metadata(recording)

    def write(f) -> None:
        w = Writer(f, compression=_compression())
        w.start(profile="", library="takeapart replay_mcap")
        schema_ids = {
            name: w.register_schema(name, "jsonschema", json.dumps(s, indent=1).encode())
            for name, s in schemas.items()
        }
        channels = {
            topic: w.register_channel(topic, "json", schema_ids[schema])
            for topic, schema in msgs.topics.items()
        }
        seq: dict[str, int] = dict.fromkeys(channels, 0)
        for ns, _, topic, data in items:
            w.add_message(
                channels[topic], log_time=ns, data=data, publish_time=ns, sequence=seq[topic]
            )
            seq[topic] += 1
        w.add_metadata(METADATA_NAME, meta)
        w.finish()

    with atomic_open(path) as f:
        write(f)
    return counts


# ---------------------------------------------------------------------------------------------
# ROS 2 (CDR) companion file
# ---------------------------------------------------------------------------------------------
_SEP = "=" * 80
_TIME_MSG = f"""{_SEP}
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
{_SEP}
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""
JOINT_STATE_MSG = (
    """std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
"""
    + _TIME_MSG
)
TF_MESSAGE_MSG = (
    f"""geometry_msgs/TransformStamped[] transforms
{_SEP}
MSG: geometry_msgs/TransformStamped
std_msgs/Header header
string child_frame_id
geometry_msgs/Transform transform
{_SEP}
MSG: geometry_msgs/Transform
geometry_msgs/Vector3 translation
geometry_msgs/Quaternion rotation
{_SEP}
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
{_SEP}
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1
"""
    + _TIME_MSG
)


def write_ros2_mcap(path, recording: dict) -> dict[str, int]:
    """Write the recording's `/tf` (tf2_msgs/msg/TFMessage) and `/{robot}/joint_states`
    (sensor_msgs/msg/JointState) as CDR to `path`, an MCAP file with the "ros2" profile that
    `ros2 bag play` can publish. Needs the `mcap-ros2-support` package (no ROS install);
    returns {topic: message count}."""
    try:
        from mcap_ros2.writer import Writer as Ros2Writer
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("write_ros2_mcap needs the mcap-ros2-support package") from e
    if not isinstance(recording, dict):
        raise ValueError(f"a recording must be a dict, not {type(recording).__name__}")
    t = _times(recording)
    robots = _robots(recording, len(t))
    parts = _bodies(recording, "parts", "id", len(t))
    obstacles = _bodies(recording, "obstacles", "name", len(t))
    out = _Messages()
    _add_tf_and_joints(out, t, robots, parts, obstacles)
    msgs = []  # decoded again as the ROS message dicts (the JSON fields are those of ROS)
    for ns, _, topic, data in out.sorted():
        m = json.loads(data)
        if topic == "/tf":
            m = {
                "transforms": [
                    {
                        "header": {
                            "stamp": _stamp(ns, "nanosec"),
                            "frame_id": tr["parent_frame_id"],
                        },
                        "child_frame_id": tr["child_frame_id"],
                        "transform": {"translation": tr["translation"], "rotation": tr["rotation"]},
                    }
                    for tr in m["transforms"]
                ]
            }
        msgs.append((ns, topic, m))
    counts = dict.fromkeys(out.topics, 0)
    for _, topic, _ in msgs:
        counts[topic] += 1
    meta = _metadata(recording)

    def write(f) -> None:
        w = Ros2Writer(f, compression=_compression())
        tf_schema = w.register_msgdef("tf2_msgs/msg/TFMessage", TF_MESSAGE_MSG)
        js_schema = w.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE_MSG)
        seq: dict[str, int] = dict.fromkeys(counts, 0)
        for ns, topic, m in msgs:
            schema = tf_schema if topic == "/tf" else js_schema
            w.write_message(topic, schema, m, log_time=ns, publish_time=ns, sequence=seq[topic])
            seq[topic] += 1
        w.add_metadata(METADATA_NAME, meta)
        w.finish()

    with atomic_open(path) as f:
        write(f)
    return counts
