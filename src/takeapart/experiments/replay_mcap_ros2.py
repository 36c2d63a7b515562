"""The ROS 2 companion file of the MCAP replay: CDR only (profile "ros2"), `/tf`
(tf2_msgs/msg/TFMessage) and `/{robot}/joint_states` (sensor_msgs/msg/JointState), encoded by
`mcap-ros2-support` from message definitions given as text (why a second file:
`takeapart.experiments.replay_mcap`).
"""

from __future__ import annotations

import json

from takeapart.experiments.replay_mcap_messages import (
    _add_tf_and_joints,
    _Messages,
    _metadata,
)
from takeapart.experiments.replay_mcap_pieces import (
    METADATA_NAME,
    _bodies,
    _compression,
    _robots,
    _stamp,
    _times,
)
from takeapart.fileio import atomic_open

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
