"""A recorded run written as MCAP (Foxglove JSON topics, and the ROS 2 CDR companion file),
read back with the mcap reader."""

from __future__ import annotations

import json
import os
from collections import Counter, defaultdict

import numpy as np
import pytest
from mcap.reader import make_reader

from takeapart.execution.executor import ReactiveExecutor
from takeapart.execution.replanner import make_planner
from takeapart.experiments import replay_mcap
from takeapart.experiments.replay_mcap import write_mcap
from takeapart.perception.detection import Detection
from takeapart.planning.queries import pick_goal
from takeapart.recording import Recorder
from takeapart.robots.ur_params import JOINT_NAMES
from takeapart.sim.runtime import SimRuntime
from takeapart.tasks.objects import TaskState
from takeapart.world.cell import Box, Cell
from takeapart.world.obstacles import ScriptedObstacle
from takeapart.world.transforms import pose

SCHEMA_OF = {
    "/tf": "foxglove.FrameTransforms",
    "/scene": "foxglove.SceneUpdate",
    "/map": "foxglove.SceneUpdate",
    "/paths": "foxglove.SceneUpdate",
    "/near_collisions": "foxglove.SceneUpdate",
    "/events": "foxglove.Log",
    "/detections": "takeapart.Detections",
    "/tasks": "takeapart.TaskStates",
}


def _pregrasp(cell, robot, cid):
    r = cell.robot(robot)
    return r.ik.solve_nearest(pick_goal(cell.component(cid)), r.observation)


@pytest.fixture(scope="module")
def recording():
    """A real short run: both robots reach across (their paths cross), a crate drifts by."""
    cell = Cell.load()
    sim = SimRuntime(cell)
    for r in cell.robots:
        sim.sim.set_joint_positions(r.name, r.observation)
    ex = ReactiveExecutor(
        cell, sim, make_planner(cell, "default", seed=1), count_planning_time=False
    )
    ex.coordinate_starts = False  # both start at once, so that the recording has near-collisions
    ex.set_known_objects([c.as_box() for c in cell.components])
    crate = Box("crate", pose((0.0, 0.7, 0.7)), np.array([0.1, 0.1, 0.1]), (0.9, 0.2, 0.1, 1))
    path = np.array([[0.0, 0.7, 0.7], [0.0, 0.5, 0.7]])
    sim.add_obstacle(ScriptedObstacle(crate, np.array([0.0, 3.0]), path))
    ex.scan()
    rec = Recorder(ex, world=sim, meta={"planner": "default", "seed": 1, "case": "mcap-test"})
    ids = [c.id for c in cell.components]
    rec.add_task_states({cid: TaskState.PENDING for cid in ids})
    ex.move("r1", _pregrasp(cell, "r1", "service_plug_1"), "service_plug_1")
    ex.move("r2", _pregrasp(cell, "r2", "leaf_cell_1"), "leaf_cell_1")
    ex.run(until=lambda: ex.t >= 0.4)
    comp = cell.component("leaf_cell_1")
    rec.add_detections(
        [
            Detection("leaf_cell", comp.T_world_part, 0.93, "fixed", extent=(0.22, 0.3, 0.035)),
            Detection("service_plug", pose((0.3, 0.1, 0.05)), 0.71, "fixed"),
        ]
    )
    rec.add_detections([Detection("leaf_cell", comp.T_world_part, 0.8, "r1_wrist")])
    rec.add_task_states(
        {cid: TaskState.IN_PROGRESS if cid == "leaf_cell_1" else TaskState.PENDING for cid in ids}
    )
    ex.run(max_time=2.6)
    sim.close()
    return rec.to_dict()


@pytest.fixture(scope="module")
def written(recording, tmp_path_factory):
    path = tmp_path_factory.mktemp("mcap") / "run.mcap"
    summary = write_mcap(path, recording)
    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        stats = reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        msgs = [
            (
                ch.topic,
                sch.name,
                sch.encoding,
                ch.message_encoding,
                m.log_time,
                m.publish_time,
                json.loads(m.data),
            )
            for sch, ch, m in reader.iter_messages(log_time_order=False)
        ]
        schemas = {s.name: json.loads(s.data) for s in stats.schemas.values()}
    return {
        "path": path,
        "summary": summary,
        "header": header,
        "stats": stats,
        "metadata": metadata,
        "msgs": msgs,
        "schemas": schemas,
    }


def _by_topic(written) -> dict[str, list]:
    out = defaultdict(list)
    for topic, *_, log_time, _, data in written["msgs"]:
        out[topic].append((log_time, data))
    return out


def _validate(value, schema: dict, where: str = "$") -> None:
    """The part of JSON Schema the writer's schemas use; every object key must be declared."""
    if value is None:
        # the one nullable field (Foxglove's schema parser has no nullable types)
        assert where.endswith(".extent"), f"{where}: null"
        return
    if "oneOf" in schema:
        assert value in [alt["const"] for alt in schema["oneOf"]], f"{where}: {value!r}"
        return
    typ = schema["type"]
    if typ == "object":
        assert isinstance(value, dict), where
        props = schema["properties"]
        missing = set(schema.get("required", ())) - set(value)
        assert not missing, f"{where}: missing {missing}"
        assert set(value) <= set(props), f"{where}: undeclared {set(value) - set(props)}"
        for k, v in value.items():
            _validate(v, props[k], f"{where}.{k}")
    elif typ == "array":
        assert isinstance(value, list), where
        assert len(value) >= schema.get("minItems", 0), where
        assert len(value) <= schema.get("maxItems", len(value)), where
        for i, v in enumerate(value):
            _validate(v, schema["items"], f"{where}[{i}]")
    elif typ in ("number", "integer"):
        ok = (int,) if typ == "integer" else (int, float)
        assert isinstance(value, ok) and not isinstance(value, bool), f"{where}: {value!r}"
        assert value >= schema.get("minimum", -np.inf), where
        assert value <= schema.get("maximum", np.inf), where
    elif typ == "string":
        assert isinstance(value, str), where
        assert value in schema.get("enum", [value]), f"{where}: {value!r}"
    elif typ == "boolean":
        assert isinstance(value, bool), where
    else:  # pragma: no cover
        raise AssertionError(f"{where}: schema type {typ!r}")


def test_topics_schemas_and_encodings(recording, written):
    robots = [r["name"] for r in recording["robots"]]
    want = dict(SCHEMA_OF) | {f"/{r}/joint_states": "takeapart.JointState" for r in robots}
    stats = written["stats"]
    got = {
        ch.topic: (
            stats.schemas[ch.schema_id].name,
            stats.schemas[ch.schema_id].encoding,
            ch.message_encoding,
        )
        for ch in stats.channels.values()
    }
    assert got == {t: (s, "jsonschema", "json") for t, s in want.items()}
    assert set(written["summary"]) == set(want)
    # schemas are written out, not {}
    for name, schema in written["schemas"].items():
        assert schema["title"] == name and schema["type"] == "object"
        assert schema["properties"], name


def test_counts_match_the_recording_and_the_summary(recording, written):
    n = len(recording["t"])
    events = recording["events"]
    near = [e for e in events if e["kind"] in ("near_collision", "stop")]
    assert n >= 50 and len(events) >= 5 and near  # a real run with near-collisions
    counts = Counter(topic for topic, *_ in written["msgs"])
    s = written["summary"]
    assert s == {t: counts.get(t, 0) for t in s}
    assert s["/tf"] == n
    for r in recording["robots"]:
        assert s[f"/{r['name']}/joint_states"] == n
    assert s["/events"] == len(events)
    assert s["/near_collisions"] == len(near)
    assert s["/map"] == len(recording["maps"])
    assert s["/detections"] == 2  # (t, fixed) and (t, r1_wrist)
    assert s["/tasks"] == len(recording["tasks"]) == 2
    assert s["/scene"] == int(np.floor(recording["t"][-1] - recording["t"][0])) + 1
    stats = written["stats"].statistics
    assert stats.message_count == len(written["msgs"]) == sum(s.values())
    by_id = {ch.id: ch.topic for ch in written["stats"].channels.values()}
    assert {by_id[i]: c for i, c in stats.channel_message_counts.items()} == {
        t: c for t, c in s.items() if c
    }


def test_log_times_never_go_backwards(recording, written):
    times = [m[4] for m in written["msgs"]]
    assert times == sorted(times)
    assert all(m[4] == m[5] for m in written["msgs"])  # publish time == log time
    for topic, seq in _by_topic(written).items():
        ts = [t for t, _ in seq]
        assert ts == sorted(ts), topic
    t = recording["t"]
    tf_times = [lt for lt, _ in _by_topic(written)["/tf"]]
    assert tf_times == [round(x * 1e9) for x in t]
    stats = written["stats"].statistics
    assert stats.message_start_time == min(times) and stats.message_end_time == max(times)


def test_every_message_validates_against_its_schema(written):
    schemas = written["schemas"]
    for topic, schema_name, *_, data in written["msgs"]:
        _validate(data, schemas[schema_name], topic)


def test_frame_transforms_and_joint_states(recording, written):
    by = _by_topic(written)
    k = len(recording["t"]) // 2
    t_ns, tf = by["/tf"][k]
    frames = {tr["child_frame_id"]: tr for tr in tf["transforms"]}
    assert all(tr["parent_frame_id"] == "world" for tr in tf["transforms"])
    for r in recording["robots"]:
        name = r["name"]
        for j, link in enumerate(r["links"]):
            tr = frames[f"{name}/{link}"]
            p = r["poses"][k][j]
            assert [tr["translation"][a] for a in "xyz"] == pytest.approx(p[:3], abs=1e-12)
            assert [tr["rotation"][a] for a in "xyzw"] == pytest.approx(p[3:], abs=1e-12)
            assert tr["timestamp"] == {"sec": t_ns // 10**9, "nsec": t_ns % 10**9}
        tcp = frames[f"{name}/tcp"]
        assert [tcp["translation"][a] for a in "xyz"] == pytest.approx(r["tcp"][k], abs=1e-12)
        assert tcp["rotation"] == frames[f"{name}/{r['links'][-1]}"]["rotation"]
    for p in recording["parts"]:
        assert f"part/{p['id']}" in frames
    assert "obstacle/crate" in frames
    assert len(frames) == sum(len(r["links"]) + 1 for r in recording["robots"]) + len(
        recording["parts"]
    ) + len(recording["obstacles"])

    for r in recording["robots"]:
        js = by[f"/{r['name']}/joint_states"]
        t_js, m = js[k]
        assert t_js == t_ns
        assert m["name"] == list(JOINT_NAMES) and len(m["name"]) == 6
        np.testing.assert_allclose(m["position"], r["q"][k], atol=1e-9, rtol=0)
        assert m["header"]["stamp"] == {"sec": t_ns // 10**9, "nanosec": t_ns % 10**9}
        assert m["effort"] == []
        q = np.array(r["q"])
        t = np.array(recording["t"])
        v = (q[k + 1] - q[k - 1]) / (t[k + 1] - t[k - 1])
        np.testing.assert_allclose(m["velocity"], v, atol=1e-5)


def _rotate(q, v):
    x, y, z, w = q
    u = np.array([x, y, z])
    v = np.asarray(v, float)
    return v + 2 * np.cross(u, np.cross(u, v) + w * v)


def test_scene_map_and_paths(recording, written):
    by = _by_topic(written)
    t0, first = by["/scene"][0]
    assert t0 == round(recording["t"][0] * 1e9)
    ents = {e["id"]: e for e in first["entities"]}
    for b in recording["static"]:
        e = ents[f"static/{b['name']}"]
        assert e["frame_id"] == "world" and len(e["cubes"]) == 1
    for r in recording["robots"]:
        links_with_shapes = {s["link"] for s in r["shapes"]}
        for li in links_with_shapes:
            frame = f"{r['name']}/{r['links'][li]}"
            e = ents[frame]
            assert e["frame_id"] == frame and e["frame_locked"]
            assert e["lifetime"] == {"sec": 0, "nsec": 0}
            assert e["spheres"]
        # a capsule's cylinder joins its end spheres: +z turned onto b - a
        s = next(s for s in r["shapes"] if np.linalg.norm(np.subtract(s["b"], s["a"])) > 0.1)
        e = ents[f"{r['name']}/{r['links'][s['link']]}"]
        a, b = np.array(s["a"]), np.array(s["b"])
        cyl = next(
            c
            for c in e["cylinders"]
            if np.allclose([c["pose"]["position"][k] for k in "xyz"], (a + b) / 2, atol=1e-9)
        )
        axis = _rotate([cyl["pose"]["orientation"][k] for k in "xyzw"], [0, 0, 1])
        np.testing.assert_allclose(axis * cyl["size"]["z"], b - a, atol=1e-9)
        assert cyl["size"]["x"] == pytest.approx(2 * s["r"])
    for p in recording["parts"]:
        e = ents[f"part/{p['id']}"]
        assert e["frame_id"] == f"part/{p['id']}" and e["frame_locked"]
    assert "obstacle/crate" in ents
    # the complete scene again every second
    for _, m in by["/scene"]:
        assert {e["id"] for e in m["entities"]} == set(ents)

    voxel = recording["meta"]["voxel_m"]
    for (_, m), snap in zip(by["/map"], recording["maps"], strict=True):
        (e,) = m["entities"]
        assert e["id"] == "occupancy" and len(e["cubes"]) == len(snap["centers"])
        assert all(c["size"] == {"x": voxel, "y": voxel, "z": voxel} for c in e["cubes"])

    last = by["/paths"][-1][1]
    assert last["deletions"][0]["type"] == 1  # each message is a full snapshot
    ids = {e["id"] for e in last["entities"]}
    for p in recording["paths"]:
        if p["t_end"] is not None and p["executed"]:
            assert f"{p['robot']}/executed" in ids
        assert f"{p['robot']}/planned" in ids
    ex = next(e for e in last["entities"] if e["id"].endswith("/executed"))
    assert ex["lines"][0]["type"] == 0 and len(ex["lines"][0]["points"]) >= 2


def test_events_near_collisions_detections_tasks(recording, written):
    by = _by_topic(written)
    logs = [m for _, m in by["/events"]]
    levels = {2: "info", 3: "warning", 4: "error"}
    for e, m in zip(recording["events"], logs, strict=True):  # same order: sorted by t
        assert m["message"].split(":")[0] == e["kind"] and m["name"] == e["robot"]
        want = (
            4
            if e["kind"] in ("stop", "failed", "task_failed")
            else (3 if e["kind"] in ("near_collision", "yield", "replan") else None)
        )
        if want is not None:
            assert m["level"] == want, (e, levels[m["level"]])
        assert m["file"] == "" and m["line"] == 0
    for _, m in by["/near_collisions"]:
        (e,) = m["entities"]
        assert e["lifetime"] == {"sec": 0, "nsec": 500_000_000}
        assert all(s["color"] == {"r": 1.0, "g": 0.0, "b": 0.0, "a": 1.0} for s in e["spheres"])
        if e["spheres"]:
            assert len(e["lines"][0]["points"]) == len(e["spheres"])

    dets = [m for _, m in by["/detections"]]
    assert [d["camera"] for d in dets] == ["fixed", "r1_wrist"]
    assert [d["label"] for d in dets[0]["detections"]] == ["leaf_cell", "service_plug"]
    assert dets[0]["detections"][0]["extent"] == pytest.approx([0.22, 0.3, 0.035])
    assert dets[0]["detections"][1]["extent"] is None
    tasks = [m for _, m in by["/tasks"]]
    states = {s["id"]: s["state"] for s in tasks[1]["states"]}
    assert states["leaf_cell_1"] == "in_progress" and states["service_plug_1"] == "pending"


def test_metadata_header_and_compression(recording, written):
    meta = written["metadata"]["takeapart"]
    assert meta["format"] == "takeapart.recording/1"
    assert meta["case"] == "mcap-test" and meta["seed"] == "1"
    assert float(meta["voxel_m"]) == recording["meta"]["voxel_m"]
    assert all(isinstance(v, str) for v in meta.values())
    chunks = written["stats"].chunk_indexes
    assert chunks and {c.compression for c in chunks} <= {"zstd", "lz4", ""}
    assert {c.compression for c in chunks} == {replay_mcap._compression().name.lower()}


def _listing(folder):
    return sorted(p.name for p in folder.iterdir())


def test_a_bad_recording_raises_and_writes_nothing(recording, tmp_path):
    path = tmp_path / "bad.mcap"
    bad = {k: v for k, v in recording.items() if k != "robots"}
    with pytest.raises(ValueError, match="'robots'"):
        write_mcap(path, bad)
    assert _listing(tmp_path) == []

    short = dict(
        recording, robots=[dict(recording["robots"][0], q=recording["robots"][0]["q"][:3])]
    )
    with pytest.raises(ValueError, match=r"robot 'r1' 'q' has shape"):
        write_mcap(path, short)
    # an existing file is left as it was
    path.write_bytes(b"old")
    with pytest.raises(ValueError, match="'t'"):
        write_mcap(path, {k: v for k, v in recording.items() if k != "t"})
    assert _listing(tmp_path) == ["bad.mcap"] and path.read_bytes() == b"old"


def test_an_error_while_writing_leaves_no_file(recording, tmp_path, monkeypatch):
    calls = []

    def boom(self, *a, **kw):
        calls.append(1)
        if len(calls) > 10:
            raise OSError("disk full")

    monkeypatch.setattr(replay_mcap.Writer, "add_message", boom)
    with pytest.raises(OSError, match="disk full"):
        write_mcap(tmp_path / "run.mcap", recording)
    assert _listing(tmp_path) == []


def test_ros2_cdr_file(recording, tmp_path):
    pytest.importorskip("mcap_ros2")
    from mcap_ros2.decoder import DecoderFactory

    path = tmp_path / "run.ros2.mcap"
    summary = replay_mcap.write_ros2_mcap(path, recording)
    n = len(recording["t"])
    names = [r["name"] for r in recording["robots"]]
    assert summary == {"/tf": n} | {f"/{r}/joint_states": n for r in names}
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        s = reader.get_summary()
        assert {
            (
                c.topic,
                c.message_encoding,
                s.schemas[c.schema_id].name,
                s.schemas[c.schema_id].encoding,
            )
            for c in s.channels.values()
        } == {("/tf", "cdr", "tf2_msgs/msg/TFMessage", "ros2msg")} | {
            (f"/{r}/joint_states", "cdr", "sensor_msgs/msg/JointState", "ros2msg") for r in names
        }
    k = n // 2
    last, seen = -1, Counter()
    with open(path, "rb") as f:
        decoded = list(make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    for _, channel, m, msg in decoded:
        assert m.log_time >= last
        last = m.log_time
        topic = channel.topic
        i = seen[topic]
        seen[topic] += 1
        if i != k:
            continue
        if topic == "/tf":
            r = recording["robots"][0]
            tr = {t.child_frame_id: t for t in msg.transforms}[f"{r['name']}/{r['links'][3]}"]
            assert tr.header.frame_id == "world"
            got = [
                tr.transform.translation.x,
                tr.transform.translation.y,
                tr.transform.translation.z,
            ]
            assert got == pytest.approx(r["poses"][k][3][:3], abs=1e-12)
        else:
            r = next(r for r in recording["robots"] if topic == f"/{r['name']}/joint_states")
            assert list(msg.name) == list(JOINT_NAMES)
            np.testing.assert_allclose(msg.position, r["q"][k], atol=1e-9, rtol=0)
            ns = round(recording["t"][k] * 1e9)
            assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == divmod(ns, 10**9)
    assert dict(seen) == summary
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]


def test_log_levels_and_stop_markers(recording, tmp_path):
    pair = {
        "a": "r1/tool_link",
        "b": "r2/tool_link",
        "d": 0.01,
        "pa": [0.0, 0.0, 0.9],
        "pb": [0.01, 0.0, 0.9],
    }
    extra = [
        {"t": 0.5, "robot": "r1", "kind": "task_start", "detail": "leaf_cell_1"},
        {"t": 0.5, "robot": "r1", "kind": "stop", "detail": "d=0.010", "pairs": [pair]},
        {"t": 0.6, "robot": "r2", "kind": "task_failed", "detail": ""},
    ]
    rec = dict(recording, events=sorted(recording["events"] + extra, key=lambda e: e["t"]))
    path = tmp_path / "levels.mcap"
    summary = write_mcap(path, rec)
    assert summary["/events"] == len(recording["events"]) + 3
    assert summary["/near_collisions"] == len(
        [e for e in rec["events"] if e["kind"] in ("near_collision", "stop")]
    )
    with open(path, "rb") as f:
        msgs = [(ch.topic, json.loads(m.data)) for _, ch, m in make_reader(f).iter_messages()]
    level = {m["message"]: m["level"] for topic, m in msgs if topic == "/events"}
    assert level["task_start: leaf_cell_1"] == 2
    assert level["stop: d=0.010"] == 4
    assert level["task_failed"] == 4
    (stop,) = [
        m["entities"][0]
        for topic, m in msgs
        if topic == "/near_collisions" and m["entities"][0]["metadata"][0]["value"] == "stop"
    ]
    centers = [[s["pose"]["position"][k] for k in "xyz"] for s in stop["spheres"]]
    assert centers == [pair["pa"], pair["pb"]]
    assert [[p[k] for k in "xyz"] for p in stop["lines"][0]["points"]] == centers
