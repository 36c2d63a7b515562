"""The package's structure (shared/DESIGN.md, "Where things live"): the layers' import graph has
no cycle, the planning stack loads no simulator, and no module is over about 500 lines.

The import graph is read from the source with `ast`, not by importing: every `import` and
`from ... import` statement counts, at module level and inside functions alike (and under
`if TYPE_CHECKING:`). A deferred import only moves *when* a dependency is paid for, not
*whether* the layers depend on each other, so a cycle through a function-level import is a
cycle all the same.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PKG = SRC / "takeapart"

# Edges (importing module, imported top-level unit) that close a cycle and whose fix needs a
# file another engineer owns in issue 13; the integrator removes each entry with its fix
# (the exact change is in /work/notes/note13-structure.md).
KNOWN_CYCLE_EDGES: dict[tuple[str, str], str] = {}

# Modules over the size limit that another engineer is splitting in issue 13 (the runtime).
KNOWN_LARGE: dict[str, str] = {
    # 515 lines: the map, its ray clearing and its self filter with the runtime's exact fast
    # paths (issue 13); split by concern when the next fast path lands there
    "takeapart/perception/occupancy.py": "the map and its fast paths (issue 13)",
}
MAX_LINES = 500


def _module_name(path: Path) -> tuple[str, bool]:
    rel = path.relative_to(SRC).with_suffix("")
    parts = list(rel.parts)
    is_pkg = parts[-1] == "__init__"
    if is_pkg:
        parts = parts[:-1]
    return ".".join(parts), is_pkg


def _imports(path: Path) -> set[str]:
    """Every takeapart module a source file names in an import statement."""
    mod, is_pkg = _module_name(path)
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = mod.split(".") if is_pkg else mod.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            out.add(target)
            out.update(f"{target}.{a.name}" for a in node.names)
    return {m for m in out if m == "takeapart" or m.startswith("takeapart.")}


def _unit(module: str) -> str | None:
    """The top-level unit a module belongs to: 'planning' for takeapart.planning.scene,
    'loop' for takeapart.loop; None for the package root."""
    parts = module.split(".")
    if len(parts) < 2:
        return None
    name = parts[1]
    return name if (PKG / name).is_dir() or (PKG / f"{name}.py").is_file() else None


def package_graph(
    ignore: dict[tuple[str, str], str] | None = None,
) -> dict[str, dict[str, set[str]]]:
    """unit -> {imported unit -> {importing modules}}, without the `ignore`d edges."""
    graph: dict[str, dict[str, set[str]]] = defaultdict(lambda: defaultdict(set))
    for path in sorted(PKG.rglob("*.py")):
        mod, _ = _module_name(path)
        a = _unit(mod)
        if a is None:
            continue
        graph[a]  # every unit is a node
        for target in _imports(path):
            b = _unit(target)
            if b is None or b == a or (ignore and (mod, b) in ignore):
                continue
            graph[a][b].add(mod)
    return graph


def cycles(graph: dict[str, dict[str, set[str]]]) -> list[list[str]]:
    """The strongly connected components with more than one unit (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, {}):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _describe(graph: dict[str, dict[str, set[str]]], comp: list[str]) -> str:
    edges = [
        f"{a} -> {b} ({', '.join(sorted(graph[a][b]))})"
        for a in comp
        for b in sorted(graph[a])
        if b in comp
    ]
    return "; ".join(edges)


def test_the_graph_reader_finds_a_known_cycle() -> None:
    # the checker itself: with the known exceptions put back, the cycles they break reappear
    # (while the exceptions exist), and a hand-made graph with a cycle is found
    assert cycles({"a": {"b": {"x"}}, "b": {"c": {"y"}}, "c": {"a": {"z"}}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b": {"x"}}, "b": {}}) == []
    g = package_graph()
    assert "robots" in g["planning"] and "world" in g["planning"]
    assert "takeapart.planning.planner" in g["planning"]["learning"]
    if KNOWN_CYCLE_EDGES:
        assert cycles(g), "exceptions listed, but no cycle without them: remove the exceptions"


def test_no_package_level_import_cycle() -> None:
    g = package_graph(KNOWN_CYCLE_EDGES)
    found = cycles(g)
    assert not found, "package-level import cycles: " + " | ".join(_describe(g, c) for c in found)


def test_every_known_cycle_edge_still_exists() -> None:
    # a stale exception would hide a new cycle through the same edge
    g = package_graph()
    stale = [(m, b) for (m, b) in KNOWN_CYCLE_EDGES if m not in g[_unit(m) or ""].get(b, set())]
    assert not stale, f"exceptions no longer needed, remove them: {stale}"


def test_layers_point_one_way() -> None:
    # the direction the cycle test alone does not fix: the lower layers know nothing of the
    # ones that use them (DESIGN.md: "a layer imports only layers above it in the cycle")
    g = package_graph(KNOWN_CYCLE_EDGES)
    forbidden = {
        "robots": {"world", "perception", "tasks", "learning", "planning", "execution", "loop",
                   "experiments", "demos", "commands"},
        "tasks": {"planning", "execution", "loop", "experiments", "demos", "commands"},
        "learning": {"planning", "execution", "loop", "experiments", "demos", "commands"},
        "planning": {"execution", "loop", "experiments", "demos", "commands", "cell_checks"},
        "grasping": {"world", "planning", "execution", "loop"},
    }
    bad = [
        f"{a} -> {b} ({', '.join(sorted(g[a][b]))})"
        for a, never in forbidden.items()
        for b in sorted(set(g.get(a, {})) & never)
    ]
    assert not bad, "imports against the layering: " + "; ".join(bad)


SIM_FREE = (
    "takeapart.planning",
    "takeapart.planning.planner",
    "takeapart.planning.queries",
    "takeapart.planning.goals",
    "takeapart.tasks",
    "takeapart.learning",
    "takeapart.grasping",
    "takeapart.robots.tcp",
)


@pytest.mark.parametrize("module", SIM_FREE)
def test_planning_stack_loads_no_simulator(module: str) -> None:
    # in a fresh interpreter (this one has loaded everything); os._exit: OMPL crashes at exit
    code = (
        "import importlib, json, os, sys\n"
        f"importlib.import_module({module!r})\n"
        "print(json.dumps(sorted(m for m in ('pybullet', 'matplotlib', 'toppra', "
        "'onnxruntime') if m in sys.modules)))\n"
        "sys.stdout.flush(); os._exit(0)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)
    loaded = json.loads(out.stdout.strip().splitlines()[-1])
    # pybullet: DESIGN.md (planning imports no simulator); matplotlib and toppra: imported
    # where a figure is drawn or a path timed, not when the stack is imported; onnxruntime:
    # the detector's, never the planner's
    assert loaded == [], f"importing {module} loads {loaded}"


def test_no_module_over_the_size_limit() -> None:
    sizes = {
        str(p.relative_to(SRC)): len(p.read_text().splitlines()) for p in PKG.rglob("*.py")
    }
    over = {p: n for p, n in sizes.items() if n > MAX_LINES and p not in KNOWN_LARGE}
    assert not over, f"modules over {MAX_LINES} lines (split them by concern): {over}"
    assert all(p in sizes for p in KNOWN_LARGE), "a listed module no longer exists"
