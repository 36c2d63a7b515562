"""The JSON schemas of the MCAP replay's messages, written out in full with Foxglove's titles
and fields (`takeapart.experiments.replay_mcap`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

from takeapart.experiments.replay_mcap_pieces import (
    DEBUG,
    DELETE_ALL,
    DELETE_MATCHING_ID,
    ERROR,
    FATAL,
    INFO,
    LINE_LIST,
    LINE_LOOP,
    LINE_STRIP,
    WARNING,
)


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
