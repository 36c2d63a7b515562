"""The lookup table: Table I as the default, and every validation error names the field."""

from __future__ import annotations

import pytest

from takeapart.errors import ConfigError
from takeapart.tasks.lookup import DEFAULT_TOOLS, LookupRow, LookupTable
from takeapart.tasks.policy import Concurrency, ReleasePolicy

TABLE_I = [
    ("screw", 1, "three_finger_gripper"),
    ("leaf_cell", 2, "vacuum_gripper"),
    ("service_plug", 3, "three_finger_gripper"),
    ("busbar", 4, "three_finger_gripper"),
    ("cable", 5, "three_finger_gripper"),
]


def test_default_is_table_one():
    table = LookupTable.default()
    assert [(r.label, r.priority, r.tool) for r in table.sorted_rows()] == TABLE_I
    assert table.row("leaf_cell").after == ("screw",)
    assert table.release == ReleasePolicy(Concurrency.SEQUENTIAL, True)
    assert all(r.safety for r in table.rows)
    assert table.source.endswith("lookup_table.yaml")


def test_predecessors_with_and_without_priority_gates():
    table = LookupTable.default()
    assert table.predecessors("leaf_cell", priority_gates=False) == {"screw"}
    assert table.predecessors("cable", priority_gates=False) == set()
    assert table.predecessors("cable", priority_gates=True) == {
        "screw",
        "leaf_cell",
        "service_plug",
        "busbar",
    }
    assert table.predecessors("screw", priority_gates=True) == set()


def test_after_closure_is_transitive():
    table = LookupTable(
        (
            LookupRow("a", 1, "vacuum_gripper"),
            LookupRow("b", 1, "vacuum_gripper", after=("a",)),
            LookupRow("c", 2, "vacuum_gripper", after=("b",)),
        )
    )
    assert table.after_closure("c") == {"a", "b"}
    assert table.after_closure("a") == set()


def _write(tmp_path, text):
    p = tmp_path / "table.yaml"
    p.write_text(text)
    return p


def _err(tmp_path, text, known_tools=DEFAULT_TOOLS) -> ConfigError:
    p = _write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        LookupTable.load(p, known_tools=known_tools)
    assert str(p) in str(info.value)
    return info.value


def test_load_a_new_row(tmp_path):
    p = _write(
        tmp_path,
        """
classes:
  - {class: screw, priority: 1, tool: three_finger_gripper}
  - {class: lid, priority: 0, tool: cutter, safety: "cut along the seam"}
release: {concurrency: concurrent, priority_gates: false}
""",
    )
    table = LookupTable.load(p, known_tools=DEFAULT_TOOLS | {"cutter"})
    assert table.labels == ("screw", "lid")
    assert table.sorted_rows()[0].label == "lid"
    assert table.release == ReleasePolicy(Concurrency.CONCURRENT, False)
    assert table.source == str(p)


def test_unknown_tool(tmp_path):
    e = _err(tmp_path, "classes:\n  - {class: screw, priority: 1, tool: hammer}\n")
    assert e.field == "classes[0].tool"
    assert "hammer" in e.problem and "vacuum_gripper" in e.problem


def test_duplicate_class(tmp_path):
    e = _err(
        tmp_path,
        "classes:\n"
        "  - {class: screw, priority: 1, tool: vacuum_gripper}\n"
        "  - {class: cable, priority: 2, tool: vacuum_gripper}\n"
        "  - {class: screw, priority: 3, tool: vacuum_gripper}\n",
    )
    assert e.field == "classes[2].class"
    assert "duplicate" in e.problem and "classes[0]" in e.problem


def test_precedence_cycle_is_named(tmp_path):
    e = _err(
        tmp_path,
        "classes:\n"
        "  - {class: busbar, priority: 2, tool: vacuum_gripper, after: [cable]}\n"
        "  - {class: cable, priority: 2, tool: vacuum_gripper, after: [service_plug]}\n"
        "  - {class: service_plug, priority: 2, tool: vacuum_gripper, after: [busbar]}\n"
        "  - {class: screw, priority: 1, tool: vacuum_gripper}\n",
    )
    assert e.field == "classes[0].after"
    assert "cycle busbar -> cable -> service_plug -> busbar" in e.problem


def test_two_class_cycle_rejected_in_code():
    with pytest.raises(ConfigError, match="cycle screw -> leaf_cell -> screw"):
        LookupTable(
            (
                LookupRow("screw", 1, "vacuum_gripper", after=("leaf_cell",)),
                LookupRow("leaf_cell", 1, "vacuum_gripper", after=("screw",)),
            )
        )


def test_unknown_class_in_after(tmp_path):
    e = _err(
        tmp_path,
        "classes:\n  - {class: leaf_cell, priority: 2, tool: vacuum_gripper, after: [bolt]}\n",
    )
    assert e.field == "classes[0].after"
    assert "'bolt'" in e.problem


def test_after_against_priority(tmp_path):
    e = _err(
        tmp_path,
        "classes:\n"
        "  - {class: screw, priority: 1, tool: vacuum_gripper, after: [cable]}\n"
        "  - {class: cable, priority: 5, tool: vacuum_gripper}\n",
    )
    assert e.field == "classes[0].after"
    assert "priority 5" in e.problem


def test_self_precedence(tmp_path):
    e = _err(tmp_path, "classes:\n  - {class: a, priority: 1, tool: vacuum_gripper, after: [a]}\n")
    assert e.field == "classes[0].after"


@pytest.mark.parametrize(
    ("text", "field", "words"),
    [
        (
            "classes:\n  - {class: a, priority: high, tool: vacuum_gripper}\n",
            "classes[0].priority",
            "integer",
        ),
        (
            "classes:\n  - {class: a, priority: true, tool: vacuum_gripper}\n",
            "classes[0].priority",
            "integer",
        ),
        (
            "classes:\n  - {class: a, priority: 1.5, tool: vacuum_gripper}\n",
            "classes[0].priority",
            "integer",
        ),
        ("classes:\n  - {class: a, tool: vacuum_gripper}\n", "classes[0].priority", "missing"),
        (
            "classes:\n  - {class: a, priority: 1, tool: vacuum_gripper, prio: 2}\n",
            "classes[0].prio",
            "unknown key",
        ),
        (
            "classes:\n  - {class: a, priority: 1, tool: vacuum_gripper, after: b}\n",
            "classes[0].after",
            "list",
        ),
        (
            "classes:\n  - {class: a, priority: 1, tool: vacuum_gripper, safety: 3}\n",
            "classes[0].safety",
            "text",
        ),
        (
            "classes:\n  - {class: Leaf Cell, priority: 1, tool: vacuum_gripper}\n",
            "classes[0].class",
            "identifier",
        ),
        (
            "classes:\n  - {class: 7, priority: 1, tool: vacuum_gripper}\n",
            "classes[0].class",
            "class name",
        ),
        ("classes:\n  - [a, 1, vacuum_gripper]\n", "classes[0]", "mapping"),
        ("classes: {a: 1}\n", "classes", "list"),
        ("classes: []\n", "classes", "at least one"),
        ("rows: []\n", "rows", "unknown key"),
        ("- a\n", "<top level>", "mapping"),
        ("classes: [\n", "<file>", "YAML"),
        (
            "classes:\n  - {class: a, priority: 1, tool: vacuum_gripper}\n"
            "release: {concurrency: parallel}\n",
            "release.concurrency",
            "sequential",
        ),
        (
            "classes:\n  - {class: a, priority: 1, tool: vacuum_gripper}\n"
            "release: {priority_gates: maybe}\n",
            "release.priority_gates",
            "true or false",
        ),
        (
            "classes:\n  - {class: a, priority: 1, tool: vacuum_gripper}\nrelease: {mode: x}\n",
            "release.mode",
            "unknown key",
        ),
    ],
)
def test_bad_types_name_the_field(tmp_path, text, field, words):
    e = _err(tmp_path, text)
    assert e.field == field
    assert words in e.problem
    assert f"field '{field}'" in str(e)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        LookupTable.load(tmp_path / "nope.yaml")


def test_rows_in_code_are_checked_too():
    row = LookupRow("a", 1, "vacuum_gripper", after=["b"])  # type: ignore[arg-type]
    assert row.after == ("b",)
    with pytest.raises(ConfigError, match=r"classes\[0\]\.after.*list of class names"):
        LookupTable((LookupRow("a", 1, "vacuum_gripper", after="b"),))  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"classes\[0\]\.tool"):
        LookupTable((LookupRow("a", 1, "cutter"),))
    assert LookupTable((LookupRow("a", 1, "cutter"),), known_tools={"cutter"}).tool("a") == "cutter"
