"""Object-level precedence by the cell's component ids (`tasks.cell_precedence`): the cell
file's `precedence` section, its checks against the table and the schedule, its resolution on
the loop's tasks, and the merge with the table's `held_by` on what is seen."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.config.schema import DEFAULT_CELL, parse_cell
from takeapart.errors import ConfigError
from takeapart.loop_schedule import schedule_policy
from takeapart.perception.detection import Detection
from takeapart.tasks.allocation import RobotCapability
from takeapart.tasks.cell_precedence import (
    CellRelation,
    cell_relations,
    check_cell_precedence,
    merge_relations,
    resolve_cell_relations,
)
from takeapart.tasks.lookup import LookupTable
from takeapart.tasks.objects import TaskState
from takeapart.tasks.planner import plan_tasks
from takeapart.tasks.policy import Concurrency, ReleasePolicy
from takeapart.tasks.precedence import held_by_relations
from takeapart.tasks.state import TaskBook
from takeapart.world.cell import Cell
from takeapart.world.transforms import pose

BASE = yaml.safe_load(DEFAULT_CELL.read_text(encoding="utf-8"))
FULL_PACK = DEFAULT_CELL.with_name("full_pack.yaml")
TABLE = LookupTable.default()
PAPER, CONCURRENT = schedule_policy("paper", TABLE), schedule_policy("concurrent", TABLE)


def cell_with(precedence, base=BASE) -> Cell:
    data = copy.deepcopy(base)
    data["precedence"] = precedence
    return Cell(parse_cell(data, "my_cell.yaml"), source="my_cell.yaml")


def refusal(precedence, policy, base=BASE) -> str:
    with pytest.raises(ConfigError) as info:
        check_cell_precedence(cell_with(precedence, base), TABLE, policy)
    return str(info.value)


# ------------------------------------------------------------------ the cell file's section
def test_either_side_is_an_id_or_a_list_and_a_disabled_part_binds_nothing():
    cell = cell_with([
        {"first": "service_plug_1", "then": ["busbar_1", "cable_1"]},
        {"first": ["screw_1", "cable_1"], "then": "leaf_cell_3"},  # screw_1 is switched off
    ])  # fmt: skip
    assert cell_relations(cell) == (
        CellRelation(0, "service_plug_1", "busbar_1"),
        CellRelation(0, "service_plug_1", "cable_1"),
        CellRelation(1, "cable_1", "leaf_cell_3"),
    )
    assert cell_relations(cell_with([])) == ()


@pytest.mark.parametrize(
    "precedence, field, words",
    [
        ([{"first": "screw_9", "then": "leaf_cell_1"}], "precedence[0].first",
         "no component 'screw_9'"),
        ([{"first": "cable_1", "then": ["leaf_cell_1", "lid"]}], "precedence[0].then",
         "no component 'lid'"),
        ([{"first": ["cable_1", "busbar_1"], "then": "cable_1"}], "precedence[0]", "before itself"),
        ([{"first": "cable_1"}], "precedence[0].then", "required field is missing"),
        ([{"first": "cable_1", "then": []}], "precedence[0].then", "at least 1 item"),
        ([{"first": 3, "then": "cable_1"}], "precedence[0].first", "valid list"),
        ([{"first": "cable_1", "then": "leaf_cell_1", "when": 1}], "precedence[0].when",
         "unknown field"),
    ],
)  # fmt: skip
def test_a_bad_relation_is_an_error_that_names_the_file_and_field(precedence, field, words):
    data = copy.deepcopy(BASE)
    data["precedence"] = precedence
    with pytest.raises(ConfigError) as info:
        parse_cell(data, "my_cell.yaml")
    assert info.value.source == "my_cell.yaml" and info.value.field == field
    assert words in info.value.problem


# ------------------------------------------------- what the table and the schedule make of it
def test_a_relation_against_the_priorities_is_refused_where_the_schedule_releases_by_them():
    rel = [{"first": "cable_1", "then": "leaf_cell_1"}]  # Table I: leaf cell 2, cable 5
    msg = refusal(rel, PAPER)
    assert "precedence[0]" in msg and "leaf_cell 2, cable 5" in msg
    assert "--schedule concurrent" in msg
    check_cell_precedence(cell_with(rel), TABLE, CONCURRENT)  # no priority gates: it can end


def test_a_relation_against_the_tables_held_by_on_the_model_is_refused_under_any_schedule():
    # the table holds the busbar behind the modules it touches (within 5 cm): the issue's
    # "busbar before either module" needs a table that says so too
    msg = refusal([{"first": "busbar_1", "then": "leaf_cell_1"}], CONCURRENT)
    assert "leaf_cell_1 holds busbar_1" in msg and "--schedule concurrent" not in msg
    # the third module does not touch the busbar: no cycle
    check_cell_precedence(cell_with([{"first": "busbar_1", "then": "leaf_cell_3"}]), TABLE,
                          CONCURRENT)  # fmt: skip


def test_a_cycle_through_two_relations_names_both():
    rels = [{"first": "cable_1", "then": "service_plug_1"},
            {"first": "service_plug_1", "then": "cable_1"}]  # fmt: skip
    msg = refusal(rels, CONCURRENT)
    assert "field 'precedence[0]'" in msg and "(precedence[1])" in msg


def test_the_interlock_first_is_accepted_by_both_schedules():
    rel = [{"first": "service_plug_1", "then": ["busbar_1", "cable_1"]}]  # 3 before 4 and 5
    for policy in (PAPER, CONCURRENT):
        check_cell_precedence(cell_with(rel), TABLE, policy)


def test_a_first_part_no_robot_can_take_is_refused():
    data = copy.deepcopy(BASE)
    for r in data["robots"]:
        r["tool"] = "vacuum_gripper"  # two vacuum arms: nothing takes the cable
    msg = refusal([{"first": "cable_1", "then": "leaf_cell_3"}], CONCURRENT, base=data)
    assert "three_finger_gripper" in msg and "no robot carries" in msg


def test_a_first_part_of_a_class_the_table_does_not_take_is_refused():
    data = copy.deepcopy(BASE)
    data["pack"]["components"].append(
        {"id": "lid_1", "label": "lid", "center": [0.0, 0.0, 0.2], "size": [0.1, 0.1, 0.01]})
    msg = refusal([{"first": "lid_1", "then": "leaf_cell_3"}], CONCURRENT, base=data)
    assert "'lid'" in msg and "does not list" in msg


def test_the_full_packs_screws_by_id_agree_with_its_table():
    full = yaml.safe_load(FULL_PACK.read_text(encoding="utf-8"))
    screws = [c for c in full["pack"]["components"] if c["label"] == "screw"]
    module = {c["id"]: c for c in full["pack"]["components"] if c["label"] == "leaf_cell"}
    rels = []
    for m, c in module.items():  # by hand: the screws over each module's footprint
        mine = [s["id"] for s in screws if abs(s["center"][0] - c["center"][0]) < c["size"][0] / 2]
        assert len(mine) == 2
        rels.append({"first": mine, "then": m})
    for policy in (PAPER, CONCURRENT):
        check_cell_precedence(cell_with(rels, full), TABLE, policy)
    # a screw after its own module is a cycle with the table's held_by on the model
    msg = refusal([{"first": "leaf_cell_1", "then": rels[0]["first"][0]}], CONCURRENT, full)
    assert "holds leaf_cell_1" in msg


# ------------------------------------------------------------- on the loop's tasks, by hand
def test_relations_resolve_through_the_cell_models_match_and_unseen_parts_hold():
    rels = (CellRelation(0, "screw_1", "leaf_cell_1"), CellRelation(0, "screw_2", "leaf_cell_1"),
            CellRelation(1, "screw_3", "leaf_cell_2"))  # fmt: skip
    # perception's ids: s_a stands for screw_1, m_1 for leaf_cell_1, m_2 for leaf_cell_2;
    # screw_2 and screw_3 have not been detected
    held, unseen = resolve_cell_relations(rels, {"s_a": "screw_1", "m_1": "leaf_cell_1",
                                                 "m_2": "leaf_cell_2"})  # fmt: skip
    assert held == {"m_1": frozenset({"s_a"})}
    assert unseen == {"m_1": ("screw_2",), "m_2": ("screw_3",)}
    held, unseen = resolve_cell_relations(rels, {"s_a": "screw_1", "s_b": "screw_2",
                                                 "m_1": "leaf_cell_1"})  # fmt: skip
    assert held == {"m_1": frozenset({"s_a", "s_b"})} and unseen == {}


def test_merge_keeps_every_hard_edge_and_drops_the_soft_ones_that_close_a_cycle():
    hard = {"b": frozenset({"a"}), "c": frozenset({"b"})}  # a before b before c
    soft = {"a": frozenset({"c", "d"}), "c": frozenset({"d"})}  # c before a: closes a cycle
    merged = merge_relations(hard, soft)
    assert merged == {"a": {"d"}, "b": {"a"}, "c": {"b", "d"}}
    assert merge_relations({}, soft) == {k: frozenset(v) for k, v in soft.items()}


def test_a_relation_by_id_holds_a_task_the_tables_rule_does_not():
    # two modules side by side and a cable; the cell says the cable comes out before
    # module 2: the table alone holds nothing here
    dets = [Detection("leaf_cell", pose((x, 0.1, 0.03)), extent=(0.2, 0.3, 0.035))
            for x in (-0.2, 0.2)] + [Detection("cable", pose((0.0, -0.2, 0.02)),
                                                extent=(0.3, 0.02, 0.02))]  # fmt: skip
    robots = [RobotCapability("R1", {"three_finger_gripper"}, [-0.85, 0.0, 0.5]),
              RobotCapability("R2", {"vacuum_gripper"}, [0.85, 0.0, 0.5])]  # fmt: skip
    conc = ReleasePolicy(Concurrency.CONCURRENT, priority_gates=False, list_order=False)
    book = TaskBook.from_detections(dets, TABLE)
    m1, cable, m2 = (o.id for o in sorted(book.objects, key=lambda o: o.position[0]))
    plain = plan_tasks(book, robots, TABLE, policy=conc)
    assert plain.held_by == {m1: frozenset(), m2: frozenset()}  # no screw: nothing holds
    assert plain.release()["R2"].task_id in (m1, m2)
    by_id, _ = resolve_cell_relations((CellRelation(0, "cable_1", "leaf_cell_2"),),
                                      {m1: "leaf_cell_1", cable: "cable_1", m2: "leaf_cell_2"})
    seen = held_by_relations(book.objects, TABLE)
    plan = plan_tasks(book, robots, TABLE, policy=conc, held_by=merge_relations(by_id, seen))
    first = plan.release()["R2"]
    assert first.task_id == m1  # module 2 waits for the cable; module 1 does not
    states = {m1: TaskState.COMPLETED, cable: TaskState.PENDING, m2: TaskState.PENDING}
    assert plan.release(states)["R2"].task_id is None
    assert cable in plan.release(states)["R2"].waiting_for
    states[cable] = TaskState.COMPLETED
    assert plan.release(states)["R2"].task_id == m2


# ------------------------------------------------ property: what is seen never deadlocks it
@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_merged_relations_hold_every_hard_edge_and_never_deadlock(seed):
    """Random tasks, a random acyclic hard relation (in priority order, as the cell check
    admits) and random soft edges in any direction; robots start released tasks and finish
    them in a random order. Invariant: no task starts before every hard predecessor, and
    every soft one kept, is completed. Liveness: every task ends up done."""
    rng = np.random.default_rng(seed)
    labels = ["leaf_cell", "service_plug", "busbar", "cable"]
    dets = [Detection(str(rng.choice(labels)), pose((float(rng.uniform(-0.5, 0.5)),
                                                     float(rng.uniform(-0.5, 0.5)), 0.0)))
            for _ in range(int(rng.integers(3, 10)))]  # fmt: skip
    robots = [RobotCapability("R1", {"three_finger_gripper"}, [-0.85, 0.0, 0.5]),
              RobotCapability("R2", {"vacuum_gripper"}, [0.85, 0.0, 0.5])]  # fmt: skip
    policy = ReleasePolicy(Concurrency.CONCURRENT, priority_gates=False, list_order=False)
    book = TaskBook.from_detections(dets, TABLE)
    tasks = {o.id: TABLE.priority(o.label) for o in book.objects}
    order = sorted(tasks, key=lambda i: (tasks[i], rng.random()))
    hard: dict[str, set[str]] = {}
    soft: dict[str, set[str]] = {}
    for a in range(len(order)):
        for b in range(a + 1, len(order)):
            if rng.random() < 0.25:
                hard.setdefault(order[b], set()).add(order[a])
            if rng.random() < 0.3:
                x, y = (order[a], order[b]) if rng.random() < 0.5 else (order[b], order[a])
                soft.setdefault(x, set()).add(y)
    hard_f = {k: frozenset(v) for k, v in hard.items()}
    merged = merge_relations(hard_f, {k: frozenset(v) for k, v in soft.items()})
    for k, v in hard_f.items():
        assert v <= merged[k]
    plan = plan_tasks(book, robots, TABLE, policy=policy, held_by=merged)
    states = dict.fromkeys(tasks, TaskState.PENDING)
    running: list[str] = []
    for _ in range(4 * len(tasks) + 4):
        if all(s == TaskState.COMPLETED for s in states.values()):
            break
        for _robot, d in plan.release(states).items():
            if d.task_id is None:
                continue
            preds = merged.get(d.task_id, frozenset())
            assert all(states[p] == TaskState.COMPLETED for p in preds), (d.task_id, states)
            states[d.task_id] = TaskState.IN_PROGRESS
            running.append(d.task_id)
        if running:
            done = running.pop(int(rng.integers(len(running))))
            states[done] = TaskState.COMPLETED
    assert all(s == TaskState.COMPLETED for s in states.values()), states


def test_the_cell_self_check_reports_what_each_schedule_makes_of_the_relations():
    from takeapart.cell_checks import precedence_releasable

    ok = precedence_releasable(cell_with([{"first": "service_plug_1", "then": "cable_1"}]), TABLE)
    assert ok.passed and ok.detail == "1 relation by id, releasable"
    paper_only = precedence_releasable(cell_with([{"first": "cable_1", "then": "leaf_cell_1"}]),
                                       TABLE)  # fmt: skip
    assert paper_only.passed
    assert paper_only.detail.startswith("--schedule paper refuses precedence[0]")
    never = precedence_releasable(cell_with([{"first": "busbar_1", "then": "leaf_cell_2"}]), TABLE)
    assert not never.passed and "--schedule concurrent refuses" in never.detail
