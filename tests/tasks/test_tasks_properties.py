"""Property tests on random tables, scenes and robot teams.

The truths here are computed independently of the library: the `after` closure by a
breadth-first search over the rows, leg lengths from the raw positions, level orders by brute
force, and the release rule by simulating execution to the end.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from takeapart.perception.detection import Detection
from takeapart.tasks.allocation import RobotCapability
from takeapart.tasks.lookup import LookupRow, LookupTable
from takeapart.tasks.objects import TaskState
from takeapart.tasks.planner import plan_tasks
from takeapart.tasks.policy import Concurrency, ReleasePolicy
from takeapart.tasks.state import TaskBook

TOOLS = ("three_finger_gripper", "vacuum_gripper", "cutter")
SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def tables(draw):
    n = draw(st.integers(1, 5))
    labels = [f"k{i}" for i in range(n)]
    prios = draw(st.lists(st.integers(1, 3), min_size=n, max_size=n))
    tools = draw(st.lists(st.sampled_from(TOOLS), min_size=n, max_size=n))
    perm = draw(st.permutations(list(range(n))))
    rows = []
    for i in range(n):
        rank = perm.index(i)
        cands = [labels[perm[k]] for k in range(rank) if prios[perm[k]] <= prios[i]]
        after = draw(st.lists(st.sampled_from(cands), unique=True, max_size=2)) if cands else []
        rows.append(LookupRow(labels[i], prios[i], tools[i], tuple(after)))
    policy = ReleasePolicy(draw(st.sampled_from(list(Concurrency))), draw(st.booleans()))
    return LookupTable(tuple(rows), frozenset(TOOLS), policy)


coord = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)


@st.composite
def problems(draw):
    table = draw(tables())
    labels = [*table.labels, "unknown_thing"]
    n = draw(st.integers(0, 12))
    dets = []
    for _ in range(n):
        label = draw(st.sampled_from(labels))
        T = np.eye(4)
        T[:3, 3] = [draw(coord), draw(coord), draw(coord)]
        dets.append(Detection(label, T))
    m = draw(st.integers(0, 3))
    robots = [
        RobotCapability(
            f"r{j}",
            frozenset(draw(st.sets(st.sampled_from(TOOLS), max_size=2))),
            [draw(coord), draw(coord), draw(coord)],
        )
        for j in range(m)
    ]
    return table, dets, robots


def closure(table: LookupTable, label: str) -> set[str]:
    after = {r.label: set(r.after) for r in table.rows}
    out: set[str] = set()
    frontier = list(after[label])
    while frontier:
        c = frontier.pop(0)
        if c not in out:
            out.add(c)
            frontier.extend(after[c])
    return out


def brute_level(start, pts, labels, table):
    best = np.inf
    for perm in itertools.permutations(range(len(pts))):
        ok = all(
            labels[perm[b]] not in closure(table, labels[perm[a]])
            for a in range(len(perm))
            for b in range(a + 1, len(perm))
        )
        if not ok:
            continue
        prev, length = start, 0.0
        for i in perm:
            length += float(np.linalg.norm(pts[i] - prev))
            prev = pts[i]
        best = min(best, length)
    return best


@SETTINGS
@given(problems())
def test_every_assignable_object_once_and_lists_respect_order_and_tools(problem):
    table, dets, robots = problem
    plan = plan_tasks(dets, robots, table)
    known = [d for d in dets if d.label in table]
    tools_all = set().union(*(r.tools for r in robots)) if robots else set()

    planned = [t for ts in plan.plan.values() for t in ts]
    ids = [t.id for t in planned] + [u.id for u in plan.unassigned]
    assert len(ids) == len(set(ids)) == len(known)  # each detected object exactly once
    assert len(plan.skipped) == len(dets) - len(known)
    n_assignable = sum(1 for d in known if table.tool(d.label) in tools_all)
    assert len(planned) == n_assignable
    assert all(u.tool not in tools_all and u.reason for u in plan.unassigned)

    by_name = {r.name: r for r in robots}
    for name, ts in plan.plan.items():
        robot = by_name[name]
        assert all(t.tool in robot.tools for t in ts)  # never a task its tools cannot do
        assert all(t.priority == table.priority(t.label) for t in ts)
        prios = [t.priority for t in ts]
        assert prios == sorted(prios)  # priority order
        for a, b in itertools.combinations(range(len(ts)), 2):
            assert ts[b].label not in closure(table, ts[a].label)  # precedence
        # legs from the raw positions
        prev = robot.ee_position
        for t in ts:
            p = np.array(t.position)
            assert t.cost_m == pytest.approx(float(np.linalg.norm(p - prev)), abs=1e-9)
            prev = p
        # each priority level is ordered optimally (brute force, small levels)
        prev = robot.ee_position
        for _, grp in itertools.groupby(ts, key=lambda t: t.priority):
            grp = list(grp)
            pts = [np.array(t.position) for t in grp]
            if len(grp) <= 6:
                truth = brute_level(prev, pts, [t.label for t in grp], table)
                assert sum(t.cost_m for t in grp) == pytest.approx(truth, abs=1e-9)
            prev = pts[-1]


def must_precede(table, policy, t, u, robot_of) -> bool:
    """Independent statement of the release rule: u must be completed before t starts."""
    if u.label in closure(table, t.label):
        return True
    if u.priority < t.priority and (
        policy.priority_gates
        or (robot_of.get(u.id) is not None and robot_of[u.id] == robot_of[t.id])
    ):
        return True
    return False


@SETTINGS
@given(problems())
def test_simulated_release_finishes_everything_not_blocked(problem):
    table, dets, robots = problem
    plan = plan_tasks(dets, robots, table)
    policy = plan.policy
    planned = {t.id: t for ts in plan.plan.values() for t in ts}
    everything = {**planned, **{u.id: u for u in plan.unassigned}}
    robot_of = {t.id: t.robot for t in planned.values()}
    states: dict[str, TaskState] = {}
    running: list[str] = []
    for _ in range(4 * len(everything) + 2):
        for robot, d in plan.release(states).items():
            if d.task_id is None:
                continue
            t = planned[d.task_id]
            assert t.robot == robot
            assert states.get(t.id, TaskState.PENDING) == TaskState.PENDING
            assert robot not in {robot_of[r] for r in running}  # one task per robot
            for u in everything.values():
                if u.id != t.id and must_precede(table, policy, t, u, robot_of):
                    assert states.get(u.id) == TaskState.COMPLETED, (t.id, u.id)
            states[t.id] = TaskState.IN_PROGRESS
            running.append(t.id)
        if policy.concurrency == Concurrency.SEQUENTIAL:
            assert len(running) <= 1
        if not running:
            break
        states[running.pop(0)] = TaskState.COMPLETED
    done = {k for k, v in states.items() if v == TaskState.COMPLETED}
    assert done == set(planned) - set(plan.blocked())


@SETTINGS
@given(problems(), st.data())
def test_rescan_keeps_ids(problem, data):
    """Re-scan the same scene shuffled, jittered by <= 1 cm, with some detections dropped:
    no new ids, exactly the dropped ones missed, nothing forgotten."""
    table, dets, _ = problem
    book = TaskBook.from_detections(dets, table)
    n_known = len(book.objects)
    keep = data.draw(st.lists(st.booleans(), min_size=len(dets), max_size=len(dets)))
    rng = np.random.default_rng(data.draw(st.integers(0, 2**31)))
    rescan = []
    for d, k in zip(dets, keep, strict=True):
        if k:
            T = np.array(d.T_world_obj)
            T[:3, 3] += rng.uniform(-0.01, 0.01, 3) / np.sqrt(3)
            rescan.append(Detection(d.label, T))
    rescan = [rescan[i] for i in rng.permutation(len(rescan))]
    book2 = book.update(rescan)
    dropped = sum(1 for d, k in zip(dets, keep, strict=True) if not k and d.label in table)
    assert book2.last_report.new == ()
    assert len(book2.last_report.missed) == dropped
    assert book2.ids == book.ids and len(book2.objects) == n_known
    assert all(s == TaskState.PENDING for s in book2.states().values())
