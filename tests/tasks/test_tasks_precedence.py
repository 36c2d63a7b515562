"""Object-level precedence (`held_by`): footprints, resolution on instances, release, checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.errors import ConfigError
from takeapart.perception.detection import Detection
from takeapart.tasks.allocation import RobotCapability
from takeapart.tasks.lookup import LookupTable
from takeapart.tasks.objects import TaskState
from takeapart.tasks.planner import plan_tasks
from takeapart.tasks.policy import Concurrency, ReleasePolicy
from takeapart.tasks.precedence import (
    footprint,
    footprint_distance,
    unmeetable_precedence,
)

P, IP, C = TaskState.PENDING, TaskState.IN_PROGRESS, TaskState.COMPLETED
F3, VAC = "three_finger_gripper", "vacuum_gripper"
SEQ = ReleasePolicy(Concurrency.SEQUENTIAL, True)
CONC = ReleasePolicy(Concurrency.CONCURRENT, False)
ROBOTS = [
    RobotCapability("R1", {F3}, [-0.85, 0.0, 0.5]),
    RobotCapability("R2", {VAC}, [0.85, 0.0, 0.5]),
]


def pose(x: float, y: float, z: float = 0.0, yaw: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = (x, y, z)
    return T


def det(label, x, y, z=0.0, extent=None, yaw=0.0) -> Detection:
    return Detection(label, pose(x, y, z, yaw), extent=extent)


# ----------------------------------------------------------------- footprints, by hand
def test_footprint_of_a_box_is_its_plan_view_rectangle():
    f = footprint(pose(1.0, 2.0, 0.3, yaw=math.pi / 2), (0.4, 0.2, 0.1))
    lo, hi = f.vertices.min(axis=0), f.vertices.max(axis=0)
    np.testing.assert_allclose(lo, [0.9, 1.8], atol=1e-12)  # turned 90 deg: 0.2 along x
    np.testing.assert_allclose(hi, [1.1, 2.2], atol=1e-12)
    assert len(f.vertices) == 4
    assert footprint(pose(1.0, 2.0), None).vertices.tolist() == [[1.0, 2.0]]


def test_footprint_distance_hand_worked_cases():
    sq = lambda x, y, s=0.2, yaw=0.0: footprint(pose(x, y, yaw=yaw), (s, s, 0.01))  # noqa: E731
    assert footprint_distance(sq(0, 0), sq(0.3, 0)) == pytest.approx(0.1)  # 0.3 - 0.1 - 0.1
    assert footprint_distance(sq(0, 0), sq(0.3, 0.4)) == pytest.approx(math.hypot(0.1, 0.2))
    assert footprint_distance(sq(0, 0), sq(0.15, 0)) == 0.0  # overlap
    assert footprint_distance(sq(0, 0, 1.0), sq(0.1, 0.1)) == 0.0  # contained, no edge crossing
    # a plus sign: two long thin bars crossing, no vertex inside the other
    bar_x = footprint(pose(0, 0), (1.0, 0.1, 0.01))
    bar_y = footprint(pose(0, 0), (0.1, 1.0, 0.01))
    assert footprint_distance(bar_x, bar_y) == 0.0
    # a square turned 45 deg: its corner is at 0.1 * sqrt(2) from its centre
    diamond = sq(0, 0, yaw=math.pi / 4)
    point = footprint(pose(0.3, 0.0), None)
    assert footprint_distance(diamond, point) == pytest.approx(0.3 - 0.1 * math.sqrt(2))


coord = st.floats(-1.0, 1.0, allow_nan=False)
size = st.floats(0.001, 0.5, allow_nan=False)


@settings(max_examples=150, deadline=None)
@given(coord, coord, size, size, coord, coord, size, size, st.integers(0, 3))
def test_axis_aligned_distance_matches_the_gap_formula(x1, y1, w1, h1, x2, y2, w2, h2, quarter):
    """Boxes turned by multiples of 90 deg are axis-aligned: the distance is the hypotenuse
    of the two gaps (an independent closed form)."""
    yaw = quarter * math.pi / 2
    a = footprint(pose(x1, y1, yaw=yaw), (w1, h1, 0.01))
    b = footprint(pose(x2, y2), (w2, h2, 0.01))
    wa, ha = (h1, w1) if quarter % 2 else (w1, h1)
    gx = max(0.0, abs(x1 - x2) - (wa + w2) / 2)
    gy = max(0.0, abs(y1 - y2) - (ha + h2) / 2)
    assert footprint_distance(a, b) == pytest.approx(math.hypot(gx, gy), abs=1e-9)
    assert footprint_distance(b, a) == pytest.approx(footprint_distance(a, b), abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(coord, coord, size, size, coord, coord, size, size, st.floats(0, 2 * math.pi))
def test_distance_is_invariant_to_turning_both(x1, y1, w1, h1, x2, y2, w2, h2, yaw):
    """Turning both boxes about the origin by the same angle moves nothing relative to each
    other: the distance stays the axis-aligned one."""
    plain = footprint_distance(
        footprint(pose(x1, y1), (w1, h1, 0.01)), footprint(pose(x2, y2), (w2, h2, 0.01))
    )
    c, s = math.cos(yaw), math.sin(yaw)

    def turned(x, y, w, h):
        return footprint(pose(c * x - s * y, s * x + c * y, yaw=yaw), (w, h, 0.01))

    got = footprint_distance(turned(x1, y1, w1, h1), turned(x2, y2, w2, h2))
    assert got == pytest.approx(plain, abs=1e-9)


# ------------------------------------------------- the default pack's geometry, by hand
MODULE = (0.22, 0.30, 0.035)
SCREW = (0.012, 0.012, 0.008)


def pack(with_busbar: bool = False, yaw: float = 0.0):
    """Three modules side by side, two screws on each (the default cell's layout), turned
    about the pack's centre by `yaw`."""
    c, s = math.cos(yaw), math.sin(yaw)

    def at(label, x, y, z, extent):
        return det(label, c * x - s * y, s * x + c * y, z, extent, yaw)

    out = [at("leaf_cell", x, 0.12, 0.0275, MODULE) for x in (-0.26, 0.0, 0.26)]
    out += [at("screw", x, 0.24, 0.049, SCREW) for x in (-0.34, -0.18, -0.08, 0.08, 0.18, 0.34)]
    if with_busbar:
        out.append(at("busbar", -0.13, -0.085, 0.014, (0.14, 0.03, 0.008)))
    return out


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2, 2.5])
def test_each_module_is_held_by_its_own_two_screws(yaw):
    plan = plan_tasks(pack(yaw=yaw), ROBOTS, policy=CONC)
    # ids follow positions (x, then y): compare by position instead of by number
    book_pos = {t.id: np.array(t.position) for ts in plan.plan.values() for t in ts}
    for module, holders in plan.held_by.items():
        m = book_pos[module]
        assert len(holders) == 2
        for h in holders:  # both screws lie over this module, 0.12 m up its long side
            local = np.array([[math.cos(-yaw), -math.sin(-yaw)], [math.sin(-yaw), math.cos(-yaw)]])
            d = local @ (book_pos[h][:2] - m[:2])
            assert abs(d[0]) <= MODULE[0] / 2 and abs(d[1] - 0.12) < 1e-9
    assert set().union(*plan.held_by.values()) == {t for t in book_pos if t.startswith("screw")}


def _ids_by_x(plan, label):
    ts = [t for ts in plan.plan.values() for t in ts if t.label == label]
    return [t.id for t in sorted(ts, key=lambda t: t.position[0])]


def test_a_screw_left_in_place_holds_its_module_back():
    plan = plan_tasks(pack(), ROBOTS, policy=CONC)
    m1, m2, m3 = _ids_by_x(plan, "leaf_cell")
    screws = _ids_by_x(plan, "screw")
    # all screws out but the second one (on module 1)
    states = {s: C for s in screws if s != screws[1]}
    d = plan.release(states)["R2"]
    assert d.task_id in {m2, m3}
    after_2_3 = {**states, m2: C, m3: C}
    d = plan.release(after_2_3)["R2"]
    assert d.task_id is None and d.waiting_for == (screws[1],)
    assert plan.release({**after_2_3, screws[1]: C})["R2"].task_id == m1


def test_the_paper_schedule_still_waits_for_every_screw():
    """Sequential with priority gates (Table I one at a time): the whole screw level first."""
    plan = plan_tasks(pack(), ROBOTS, policy=SEQ)
    screws = _ids_by_x(plan, "screw")
    states = {s: C for s in screws[2:]}  # module 1's screws still in
    assert plan.release(states)["R2"].task_id is None
    assert plan.release({s: C for s in screws})["R2"].task_id is not None


def test_a_module_without_extent_is_held_by_every_screw():
    dets = pack()
    dets[0] = Detection("leaf_cell", dets[0].T_world_obj, extent=None)
    plan = plan_tasks(dets, ROBOTS, policy=CONC)
    held = [v for v in plan.held_by.values() if len(v) == 6]
    assert len(held) == 1  # the one with no extent: the class-level reading


BUSBAR_TABLE = """
classes:
  - {class: screw, priority: 1, tool: three_finger_gripper}
  - {class: busbar, priority: 2, tool: three_finger_gripper}
  - class: leaf_cell
    priority: 3
    tool: vacuum_gripper
    after: [screw]
    held_by: [{class: screw, within_m: 0.0}, {class: busbar, within_m: 0.05}]
release: {concurrency: concurrent, priority_gates: false}
"""


def test_the_busbar_joining_modules_1_and_2_holds_both_and_not_3():
    table = LookupTable.from_yaml(BUSBAR_TABLE, source="busbar.yaml")
    plan = plan_tasks(pack(with_busbar=True), ROBOTS, table)
    m1, m2, m3 = _ids_by_x(plan, "leaf_cell")
    (bus,) = _ids_by_x(plan, "busbar")
    assert bus in plan.held_by[m1] and bus in plan.held_by[m2]
    assert bus not in plan.held_by[m3]
    screws_out = {s: C for s in _ids_by_x(plan, "screw")}
    assert plan.release(screws_out)["R2"].task_id == m3
    assert plan.release({**screws_out, m3: C})["R2"].waiting_for == (bus,)


# ----------------------------------------------------------------------- validation
def _table(held_by: str, extra: str = "") -> str:
    return f"""
classes:
  - {{class: screw, priority: 1, tool: three_finger_gripper{extra}}}
  - {{class: leaf_cell, priority: 2, tool: vacuum_gripper, held_by: {held_by}}}
"""


@pytest.mark.parametrize(
    "held_by, extra, field, words",
    [
        ("[{class: bolt}]", "", "classes[1].held_by[0].class", "unknown class 'bolt'"),
        ("[{class: leaf_cell}]", "", "classes[1].held_by[0].class", "held by itself"),
        ("[{class: screw, within_m: -0.1}]", "", "held_by[0].within_m", "finite distance"),
        ("[{class: screw, within_m: .nan}]", "", "held_by[0].within_m", "finite distance"),
        ("[{class: screw, within_m: near}]", "", "held_by[0].within_m", "expected metres"),
        ("[{class: screw, radius: 1}]", "", "held_by[0].radius", "unknown key"),
        ("[{class: screw}, {class: screw}]", "", "held_by[1].class", "twice"),
        ("screw", "", "classes[1].held_by", "expected a list"),
        ("[{class: screw}]", ", after: [leaf_cell]", "classes[0].after", "precedence cycle"),
    ],
)
def test_bad_held_by_is_a_clear_error(held_by, extra, field, words):
    with pytest.raises(ConfigError) as e:
        LookupTable.from_yaml(_table(held_by, extra), source="t.yaml")
    msg = str(e.value)
    assert "t.yaml" in msg and field in msg and words in msg


def test_held_by_a_later_priority_is_refused():
    text = """
classes:
  - {class: leaf_cell, priority: 2, tool: vacuum_gripper, held_by: [{class: busbar}]}
  - {class: busbar, priority: 4, tool: three_finger_gripper}
"""
    with pytest.raises(ConfigError, match=r"classes\[0\]\.held_by.*priority 4"):
        LookupTable.from_yaml(text, source="t.yaml")


def test_held_by_cycle_at_one_priority_is_refused():
    text = """
classes:
  - {class: a, priority: 1, tool: vacuum_gripper, held_by: [{class: b}]}
  - {class: b, priority: 1, tool: vacuum_gripper, after: [a]}
"""
    with pytest.raises(ConfigError, match="precedence cycle"):
        LookupTable.from_yaml(text, source="t.yaml")


def test_unmeetable_precedence_names_the_missing_tool():
    table = LookupTable.default()
    assert unmeetable_precedence(table, {F3, VAC}) == []
    reasons = unmeetable_precedence(table, {VAC})
    assert any("'leaf_cell' waits for class 'screw'" in r and F3 in r for r in reasons)


def test_table_round_trips_through_its_dict():
    table = LookupTable.from_yaml(BUSBAR_TABLE, source="b.yaml")
    again = LookupTable.from_mapping(table.to_dict(), source="again")
    assert again.row("leaf_cell").held_by == table.row("leaf_cell").held_by


# ------------------------------------------- property: nothing starts before its holders
@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_no_task_starts_before_its_predecessors_and_all_finish(seed):
    """Random scenes and random object-level rules; robots start released tasks and finish
    them in a random order. Invariant: when a task starts, every task that holds it, every
    task of a class-level predecessor and every earlier-priority task of its own list is
    completed. Liveness: every task ends up done (the rule never deadlocks)."""
    rng = np.random.default_rng(seed)
    labels = ["a", "b", "c", "d"]
    prio = {lab: int(p) for lab, p in zip(labels, sorted(rng.integers(1, 4, size=4)), strict=True)}
    tool = {lab: (F3 if rng.random() < 0.5 else VAC) for lab in labels}
    rows = []
    for lab in labels:
        earlier = [x for x in labels if prio[x] < prio[lab]]
        held = [x for x in earlier if rng.random() < 0.6]
        after = [x for x in earlier if x not in held and rng.random() < 0.3]
        rows.append(
            {
                "class": lab,
                "priority": prio[lab],
                "tool": tool[lab],
                "after": after,
                "held_by": [{"class": x, "within_m": float(rng.uniform(0, 0.1))} for x in held],
            }
        )
    table = LookupTable.from_mapping({"classes": rows}, source="random")
    dets = [
        det(
            str(rng.choice(labels)),
            float(rng.uniform(-0.5, 0.5)),
            float(rng.uniform(-0.5, 0.5)),
            extent=None if rng.random() < 0.2 else tuple(rng.uniform(0.01, 0.3, 3)),
        )
        for _ in range(int(rng.integers(3, 12)))
    ]
    plan = plan_tasks(dets, ROBOTS, table, policy=CONC)
    all_tasks = {t.id: t for ts in plan.plan.values() for t in ts}
    states = dict.fromkeys(all_tasks, P)
    running: list[str] = []
    for _ in range(4 * len(all_tasks) + 4):
        if all(s == C for s in states.values()):
            break
        for robot, d in plan.release(states).items():
            if d.task_id is None:
                continue
            t = all_tasks[d.task_id]
            preds = set(plan.held_by.get(t.id, ())) | {
                u.id
                for u in all_tasks.values()
                if u.label in table.predecessors(t.label, priority_gates=False, object_level=True)
                or (u.robot == robot and u.priority < t.priority)
            }
            assert all(states[p] == C for p in preds if p != t.id), (t.id, preds, states)
            states[t.id] = IP
            running.append(t.id)
        if running:  # one random running task finishes
            done = running.pop(int(rng.integers(len(running))))
            states[done] = C
    assert all(s == C for s in states.values()), states
