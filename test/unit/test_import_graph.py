"""The import graph of the project's modules: dependencies point one way and go round nowhere.

Every .py under mrr_ftc_nodes/ and mrr_sim_bridge/ is parsed with ast; every import counts,
at module top or inside a function, relative ones resolved against the importing module.
``import a.b`` and ``from a.b import c`` are imports of the module a.b (its ``__init__`` when
a.b is a package), and of a.b.c instead when that is a module. The parent packages that Python
runs first are not counted: a package whose ``__init__`` imports its own submodules would
otherwise be a cycle with each of them.

* ``mrr_ftc_nodes`` (robot side) imports nothing from ``mrr_sim_bridge`` (simulation, host
  tools);
* no cycle between project modules.

That mrr_ftc_nodes/core/ and mrr_sim_bridge/physics/ import no ROS package is
``test_guards.test_core_and_physics_import_no_ros_package``.
"""
from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("mrr_ftc_nodes", "mrr_sim_bridge")
ROBOT_SIDE, SIM_SIDE = PACKAGES

# TEMPORARY: removed by the engine/params refactors. Each entry is the set of modules of one
# strongly connected component of the graph; the lead empties this set.
@dataclass(frozen=True)
class Import:
    source: str          # importing module, dotted
    target: str          # imported module (or package), dotted, absolute
    path: Path           # of the importing file, relative to the project root
    line: int


def module_files(root: Path, packages=PACKAGES) -> dict[str, Path]:
    """Dotted module name -> file relative to ``root``, for every .py of ``packages``; a
    package is named by its ``__init__.py``."""
    out = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            rel = path.relative_to(root)
            parts = list(rel.with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = rel
    return out


def imports_of(root: Path, name: str, path: Path, modules: dict[str, Path]) -> list[Import]:
    """Every import in the file of module ``name``, resolved to absolute dotted names: the
    project module imported when there is one, else the name as written."""
    is_package = path.name == "__init__.py"
    found = []
    for node in ast.walk(ast.parse((root / path).read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found += [Import(name, alias.name, path, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")
                if not is_package:
                    base = base[:-1]
                base = base[:len(base) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            for alias in node.names:
                sub = f"{module}.{alias.name}"
                found.append(Import(name, sub if sub in modules else module, path, node.lineno))
    return found


def project_imports(root: Path = ROOT, packages=PACKAGES) -> list[Import]:
    modules = module_files(root, packages)
    return [imp for name, path in modules.items()
            for imp in imports_of(root, name, path, modules)
            if imp.target.split(".")[0] in packages]


def graph(imports: list[Import], modules) -> dict[str, set[str]]:
    edges: dict[str, set[str]] = {name: set() for name in modules}
    for imp in imports:
        if imp.target in modules:
            edges[imp.source].add(imp.target)
    return edges


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """One cycle (a -> ... -> a) per strongly connected component that has one (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[set[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.add(w)
                if w == v:
                    break
            if len(component) > 1 or v in edges[v]:
                components.append(component)

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return [_cycle_in(c, edges) for c in components]


def _cycle_in(component: set[str], edges) -> list[str]:
    """A shortest cycle through the component's first module, as a path a -> ... -> a."""
    start = min(component)
    paths = {start: [start]}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(edges[v] & component):
                if w == start:
                    return paths[v] + [start]
                if w not in paths:
                    paths[w] = paths[v] + [w]
                    nxt.append(w)
        frontier = nxt
    raise AssertionError(f"no cycle in {component}")


def wrong_way(imports: list[Import]) -> list[str]:
    return [f"{imp.path}:{imp.line}: {imp.source} imports {imp.target}" for imp in imports
            if imp.source.split(".")[0] == ROBOT_SIDE and imp.target.split(".")[0] == SIM_SIDE]


def new_cycles(found: list[list[str]]) -> list[str]:
    return [" -> ".join(c) for c in found]


# --------------------------------------------------------------------------- the project
@pytest.fixture(scope="module")
def project():
    modules = module_files(ROOT)
    imports = project_imports(ROOT)
    return modules, imports, graph(imports, modules)


def test_the_graph_sees_the_project(project):
    modules, imports, edges = project
    assert {"mrr_ftc_nodes.core.module", "mrr_sim_bridge.tools.cli",
            "mrr_sim_bridge.campaign"} <= set(modules)
    # a package's __init__ is seen (nested imports: the checker test below)
    assert "mrr_sim_bridge.baselines" in edges["mrr_sim_bridge.tools.cli"]
    assert "mrr_sim_bridge.campaign.matrix" in edges["mrr_sim_bridge.campaign"]


def test_robot_side_imports_nothing_from_the_simulation(project):
    _, imports, _ = project
    assert wrong_way(imports) == []


def test_no_import_cycle_between_project_modules(project):
    _, _, edges = project
    assert new_cycles(cycles(edges)) == []


# --------------------------------------------------------------------------- the checker
def write(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_checker_finds_wrong_way_imports_and_cycles(tmp_path):
    write(tmp_path, {
        "mrr_ftc_nodes/__init__.py": "",
        "mrr_ftc_nodes/core/__init__.py": "from .a import A\n",
        "mrr_ftc_nodes/core/a.py": "A = 1\n",
        "mrr_ftc_nodes/node.py": "def f():\n    from mrr_sim_bridge.tools import cli\n",
        "mrr_sim_bridge/__init__.py": "",
        "mrr_sim_bridge/x.py": "from . import y\n",
        "mrr_sim_bridge/y.py": "def g():\n    import mrr_sim_bridge.tools\n",
        "mrr_sim_bridge/tools/__init__.py": "from ..x import something\n",
        "mrr_sim_bridge/tools/cli.py": "from mrr_ftc_nodes.core import A\n",
    })
    modules = module_files(tmp_path)
    imports = project_imports(tmp_path)
    edges = graph(imports, modules)
    assert wrong_way(imports) == [
        "mrr_ftc_nodes/node.py:2: mrr_ftc_nodes.node imports mrr_sim_bridge.tools.cli"]
    assert edges["mrr_ftc_nodes.core"] == {"mrr_ftc_nodes.core.a"}      # relative, package
    assert edges["mrr_sim_bridge.tools.cli"] == {"mrr_ftc_nodes.core"}  # a name, not a module
    assert cycles(edges) == [["mrr_sim_bridge.tools", "mrr_sim_bridge.x", "mrr_sim_bridge.y",
                              "mrr_sim_bridge.tools"]]
    assert new_cycles(cycles(edges)) == [
        "mrr_sim_bridge.tools -> mrr_sim_bridge.x -> mrr_sim_bridge.y -> mrr_sim_bridge.tools"]
