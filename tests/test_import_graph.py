"""The import graph of the whole package (issue 24, items 1 and 8).

Every ``import`` statement of every module of :mod:`hldesign` (parsed, not run; also the
imports inside functions) is an edge from its module to the hldesign module it names
(``from hldesign.a import b`` names ``hldesign.a.b`` when that is a module, else
``hldesign.a``; relative imports resolved; the implicit import of parent packages is not
an edge).

* Nothing imported at import time (module level) closes a cycle, anywhere in the package.
* Counting the deferred imports (inside functions) too, there is no cycle either
  (:data:`KNOWN_DEFERRED_CYCLES` is empty): a new one fails.
  ``hldesign.design`` (``tests/test_design_formulations.py``), ``hldesign.executors``,
  ``hldesign.study`` and ``hldesign.sweep`` have none.
"""

from __future__ import annotations

import ast
from pathlib import Path

import hldesign

PACKAGE = Path(hldesign.__file__).resolve().parent

#: Cycles that close only through imports inside functions (run when called, after every
#: module is loaded): none left.
KNOWN_DEFERRED_CYCLES: set = set()


def package_files() -> dict:
    """``{dotted module name: path}`` of every module of the package."""
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _imports(tree: ast.AST):
    """``(node, deferred)`` for every import statement (deferred: inside a function)."""
    def walk(node, deferred):
        for child in ast.iter_child_nodes(node):
            inner = deferred or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                   ast.Lambda))
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                yield child, deferred
            yield from walk(child, inner)

    yield from walk(tree, False)


def _named(node, package: str, modules: dict) -> list[str]:
    """The dotted names an import statement names (relative ones resolved)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    base = node.module or ""
    if node.level:
        up = package.split(".")[:len(package.split(".")) - node.level + 1]
        base = ".".join(up + ([base] if base else []))
    return [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]


def _module_of(name: str, modules: dict) -> str | None:
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def import_graph(deferred: bool = True) -> dict:
    """``{module: {hldesign modules it imports}}``; ``deferred=False``: module level only."""
    modules = package_files()
    graph = {}
    for mod, path in modules.items():
        package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        deps = set()
        for node, inside in _imports(ast.parse(path.read_text())):
            if inside and not deferred:
                continue
            for name in _named(node, package, modules):
                target = _module_of(name, modules) if name.split(".")[0] == "hldesign" else None
                if target and target != mod:
                    deps.add(target)
        graph[mod] = deps
    return graph


def _reachable(graph: dict, start: str) -> set:
    """Every module reachable from ``start`` by one or more imports."""
    seen, todo = set(), list(graph.get(start, ()))
    while todo:
        v = todo.pop()
        if v not in seen:
            seen.add(v)
            todo.extend(graph.get(v, ()))
    return seen


def cycles(graph: dict) -> set:
    """The strongly connected components of more than one module: the modules that reach
    each other."""
    reach = {v: _reachable(graph, v) for v in graph}
    found = set()
    for v in graph:
        component = frozenset({v} | {w for w in reach[v] if v in reach.get(w, ())})
        if len(component) > 1:
            found.add(component)
    return found


def test_the_cycle_finder_finds_cycles():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == {frozenset("abc")}
    assert cycles({"a": {"b"}, "b": set()}) == set()


def test_the_graph_covers_the_whole_package():
    graph = import_graph()
    assert len(graph) > 100
    assert {"hldesign.execution", "hldesign.executors.registry", "hldesign.cli.main",
            "hldesign.design.nlp", "hldesign.model.capsule"} <= set(graph)
    # edges are real: the facade imports the registry, the registry every backend
    assert "hldesign.executors.registry" in graph["hldesign.execution"]
    assert {"hldesign.executors.serial", "hldesign.executors.processes",
            "hldesign.executors.dask"} <= graph["hldesign.executors.registry"]


def test_no_import_cycle_at_import_time():
    found = cycles(import_graph(deferred=False))
    assert not found, [sorted(c) for c in found]


def test_deferred_import_cycles_are_only_the_known_ones():
    found = cycles(import_graph())
    assert found == KNOWN_DEFERRED_CYCLES, (
        [sorted(c) for c in found - KNOWN_DEFERRED_CYCLES],
        [sorted(c) for c in KNOWN_DEFERRED_CYCLES - found])
    clean = ("hldesign.design.", "hldesign.executors.", "hldesign.study.", "hldesign.sweep.",
             "hldesign.execution")
    assert not any(m.startswith(clean) for c in found for m in c)
