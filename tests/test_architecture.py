"""The layers of labquake and what may import what, read from the source's import statements.

Every ``import`` and ``from ... import`` counts, also those inside functions (a lazy
import is still a dependency); only those under ``if TYPE_CHECKING:`` do not (they name a
type and run nothing).  docs/architecture.md draws the same layers.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# source folder -> import package (the setuptools package-dir mapping of pyproject.toml)
FOLDERS = {
    "labquake": "labquake",
    "solver": "labquake.solver",
    "catalog": "labquake.catalog",
    "stats": "labquake.stats",
    "data_schema": "labquake.data_schema",
}

# Between the parts of the pipeline: a module may import its own part and the parts of a
# lower rank.  ``labquake`` itself (its __init__: the version; ``_lazy``, the subpackages'
# lazy namespaces; ``_paths``, the commands' output checks) is below everything.
PART_RANK = {
    "labquake": 0,
    "labquake.data_schema": 1,
    "labquake.solver": 2,
    "labquake.catalog": 2,
    "labquake.stats": 3,
    "labquake.app": 4,  # the console script and the pipelines: cli, pipeline, report, sweep
}
# Inside the solver, by room: a module may import its own room and lower ones.
SOLVER_RANK = {
    "model": 0,  # the struct-of-arrays every physics part reads and fills
    "grains": 1,
    "contact": 1,
    "continuum": 1,
    "loading": 1,
    "integration": 2,  # the step, its kernels, the stable-step bound, the stage driver
    "experiments": 3,  # triaxial, sawcut, shear, reflection: assemblies and measurements
    "scenes": 4,  # TOML + frozen dataclasses, mapped to the experiments
    "output": 5,  # history variables, stations, writer, checkpoints
    "drivers": 6,  # simulate / resume, the fault and triaxial runners
    "tools": 7,  # labquake simulate, labquake bench
    "": 8,  # labquake.solver itself: the public API
}


def _modules() -> dict[str, Path]:
    out = {}
    for folder, package in FOLDERS.items():
        for path in (ROOT / folder).rglob("*.py"):
            parts = list(path.relative_to(ROOT / folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join([package, *parts])] = path
    return out


def _type_checking_nodes(tree) -> set[int]:
    """ids of the import nodes under ``if TYPE_CHECKING:``."""
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If):
            test = node.test
            name = getattr(test, "id", None) or getattr(test, "attr", None)
            if name == "TYPE_CHECKING":
                for inner in node.body:
                    for sub in ast.walk(inner):
                        skip.add(id(sub))
    return skip


def import_graph() -> dict[str, set[str]]:
    """module -> the labquake modules it imports (the longest existing prefix of each)."""
    modules = _modules()
    graph = {}
    for module, path in modules.items():
        tree = ast.parse(path.read_text(), str(path))
        skip = _type_checking_nodes(tree)
        package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
        deps = set()
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[: len(base) - (node.level - 1)]
                    stem = ".".join(base + ([node.module] if node.module else []))
                else:
                    stem = node.module or ""
                # ``from pkg import name`` imports the submodule pkg.name when there is one
                targets = [f"{stem}.{a.name}" if f"{stem}.{a.name}" in modules else stem
                           for a in node.names]  # fmt: skip
            else:
                continue
            for target in targets:
                if not target.startswith("labquake"):
                    continue
                while target not in modules and "." in target:
                    target = target.rsplit(".", 1)[0]
                if target != module:
                    deps.add(target)
        graph[module] = deps
    return graph


def part_of(module: str) -> str:
    for part in ("labquake.data_schema", "labquake.solver", "labquake.catalog", "labquake.stats"):
        if module == part or module.startswith(part + "."):
            return part
    # the package's own base: its __init__ (the version), the lazy namespaces of the
    # subpackages (labquake/_lazy.py) and the commands' output checks (labquake/_paths.py)
    base = ("labquake", "labquake._lazy", "labquake._paths")
    return "labquake" if module in base else "labquake.app"


def solver_room(module: str) -> str:
    rest = module[len("labquake.solver") :].lstrip(".")
    return rest.split(".", 1)[0]


def violations(graph: dict[str, set[str]]) -> list[str]:
    """Every import of a higher layer by a lower one, as ``a -> b (why)``."""
    bad = []
    for module, deps in sorted(graph.items()):
        for dep in sorted(deps):
            pa, pb = part_of(module), part_of(dep)
            if PART_RANK[pb] > PART_RANK[pa] or (
                pa != pb and PART_RANK[pa] == PART_RANK[pb]
            ):
                bad.append(f"{module} -> {dep} ({pa} may not import {pb})")
                continue
            if pa == pb == "labquake.solver":
                ra, rb = solver_room(module), solver_room(dep)
                if SOLVER_RANK[rb] > SOLVER_RANK[ra]:
                    bad.append(f"{module} -> {dep} (solver room {ra!r} may not import {rb!r})")
    return bad


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, on_stack, stack, out = {}, {}, set(), [], []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_every_module_has_a_layer():
    graph = import_graph()
    assert len(graph) > 80  # the walk found the packages, not empty folders
    for module in graph:
        assert part_of(module) in PART_RANK
        if part_of(module) == "labquake.solver":
            assert solver_room(module) in SOLVER_RANK, f"{module} is in no room of the solver"


def test_no_lower_layer_imports_a_higher_one():
    assert violations(import_graph()) == []


def test_no_import_cycles():
    assert cycles(import_graph()) == []


@pytest.mark.parametrize(
    "graph, expected",
    [
        ({"labquake.solver.model": {"labquake.solver.integration.dynamics"}},
         "solver room 'model' may not import 'integration'"),
        ({"labquake.solver.drivers.fault": {"labquake.catalog.detect"}},
         "labquake.solver may not import labquake.catalog"),
        ({"labquake.data_schema.run": {"labquake.stats.friction"}},
         "labquake.data_schema may not import labquake.stats"),
        ({"labquake.stats.friction": {"labquake.pipeline"}},
         "labquake.stats may not import labquake.app"),
    ],
)  # fmt: skip
def test_the_checks_see_a_wrong_import(graph, expected):
    (found,) = violations(graph)
    assert expected in found


def test_the_checks_see_a_cycle_through_lazy_imports(tmp_path):
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(graph) == [["a", "b", "c"]]
    # a function-level import is read like a top-level one, a TYPE_CHECKING one is not
    source = (
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from labquake.stats import b_value\n"
        "def f():\n    from labquake.catalog import detect_events\n"
    )
    tree = ast.parse(source)
    skip = _type_checking_nodes(tree)
    seen = {node.module for node in ast.walk(tree)
            if isinstance(node, ast.ImportFrom) and id(node) not in skip}  # fmt: skip
    assert seen == {"typing", "labquake.catalog"}
