"""Nothing outside experiments/ depends on the built-in cell: no module names its robots
(`r1`, `r2`), its ids (`leaf_cell_1`, `busbar_1`, ...), its name, or its coordinates.

The check reads the code, not the text: each module's syntax tree, without docstrings and
comments (where an id may appear as an example). It flags a string that is a default robot
name, a string that names a default id or the cell's name, and a literal vector of 2-3
numbers whose x, y are a position of the built-in cell (a base, a part, a drop-off, a camera).
A string with "e.g." is help text giving an example. Left out: experiments/ (the case
studies keep their own set-ups), bench/ (the default cell's own benchmark query sets) and the
built-in cell's YAML itself.
"""

from __future__ import annotations

import ast
import re
from importlib import resources
from pathlib import Path

import pytest
import yaml

SRC = Path(str(resources.files("takeapart")))
EXCLUDED = ("experiments", "bench")
DEFAULT = yaml.safe_load((SRC / "config" / "default_cell.yaml").read_text())

ROBOTS = {r["name"] for r in DEFAULT["robots"]}
IDS = {c["id"] for c in DEFAULT["pack"]["components"]}
NAMES = IDS | {DEFAULT["name"], DEFAULT["pack"]["name"]} | {
    r["camera"]["name"] for r in DEFAULT["robots"] if r.get("camera")
} | {b["name"] for b in DEFAULT["static"] if b.get("mount_for")}
_ALT = "|".join(map(re.escape, sorted(NAMES)))
WORDS = re.compile(rf"(?<![A-Za-z0-9_])({_ALT})(?![A-Za-z0-9_])")


def _xy(points) -> set[tuple[float, float]]:
    return {(round(float(p[0]), 4), round(float(p[1]), 4)) for p in points}


POINTS = _xy(
    [r["base"]["xyz"] for r in DEFAULT["robots"]]
    + [r["observation"]["camera_position"] for r in DEFAULT["robots"] if r.get("observation")]
    + [c["center"] for c in DEFAULT["pack"]["components"]]
    + [d["center"] for d in DEFAULT["dropoffs"]]
    + [c["position"] for c in DEFAULT["cameras"]]
) - {(0.0, 0.0)}


def modules() -> list[Path]:
    return sorted(
        p for p in SRC.rglob("*.py")
        if p.relative_to(SRC).parts[0] not in EXCLUDED
    )  # fmt: skip


def _docstrings(tree: ast.AST) -> set[int]:
    """ids of the string constants that are docstrings or bare string statements."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            out.add(id(node.value))
    return out


def _number(node: ast.AST) -> float | None:
    if isinstance(node, ast.Constant) and isinstance(node.value, int | float) and not isinstance(
        node.value, bool
    ):
        return float(node.value)
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        v = _number(node.operand)
        return None if v is None else -v
    return None


def findings(source: str, name: str = "<test>") -> list[str]:
    """What in `source` depends on the built-in cell, one line each."""
    tree = ast.parse(source)
    skip = _docstrings(tree)
    out = []
    for node in ast.walk(tree):
        where = f"{name}:{getattr(node, 'lineno', '?')}"
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in skip:
            if node.value in ROBOTS:
                out.append(f"{where}: robot name {node.value!r}")
            if "e.g." in node.value:  # help text giving an example, not a dependency
                continue
            for m in WORDS.finditer(node.value):
                out.append(f"{where}: built-in cell's {m.group(1)!r} in {node.value!r}")
        elif isinstance(node, ast.List | ast.Tuple) and 2 <= len(node.elts) <= 3:
            vals = [_number(e) for e in node.elts]
            if all(v is not None for v in vals):
                xy = (round(vals[0], 4), round(vals[1], 4))  # type: ignore[arg-type]
                if xy in POINTS:
                    out.append(f"{where}: built-in cell's position {xy} in a literal")
    return out


@pytest.mark.parametrize(
    "code",
    [
        'cell.robot("r1")',
        'if robot == "r2": pass',
        'part = "leaf_cell_1"',
        'msg = f"{x} next to busbar_1"',
        'help = "the part to pick"; target = "service_plug_1"',
        "lo = np.array([0.29, -0.575, 0.0])",
        "base = (-0.85, 0.0)",
        'name = "dual_ur10e_ev_pack"',
    ],
)
def test_the_check_catches_a_real_dependency(code: str) -> None:
    assert findings(code), code


@pytest.mark.parametrize(
    "code",
    [
        '"""Robot `r1` picks `leaf_cell_1` (an example)."""',
        "x = 1  # e.g. cell.robot('r1')",
        'robot = "r10"',
        'label = "leaf_cell"',
        'key = "leaf_cell_10"',
        'help = "Component id, e.g. cable_1."',
        "p = [0.0, 0.0, 0.1]",
        "def f():\n    '''r2 and busbar_1'''\n    return 0",
    ],
)
def test_the_check_lets_examples_and_generic_code_pass(code: str) -> None:
    assert findings(code) == [], code


def test_no_module_outside_experiments_names_the_built_in_cell() -> None:
    assert modules(), SRC
    found = [f for p in modules() for f in findings(p.read_text(), str(p.relative_to(SRC)))]
    assert found == [], "\n".join(found)
