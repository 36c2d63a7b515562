"""A recorded run (`takeapart.recording`) as an MCAP file for Foxglove.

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

The code: `replay_mcap_pieces` (constants, checks of the recording, message pieces),
`replay_mcap_schemas` (the JSON schemas), `replay_mcap_messages` (the messages per topic),
this module (the JSON file) and `replay_mcap_ros2` (the CDR file, re-exported here).
"""

from __future__ import annotations

import json

from mcap.writer import Writer

from takeapart.experiments.replay_mcap_messages import (
    _metadata,
    build_messages,
)
from takeapart.experiments.replay_mcap_pieces import (
    METADATA_NAME,
    _compression,
)
from takeapart.experiments.replay_mcap_ros2 import write_ros2_mcap as write_ros2_mcap
from takeapart.experiments.replay_mcap_schemas import SCHEMAS
from takeapart.fileio import atomic_open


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
