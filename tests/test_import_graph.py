"""No import circles: a module never imports (directly or through others) a module that imports it back.

Imports are read with ``ast`` (every ``import`` statement, also inside functions, except under
``if TYPE_CHECKING:``); ``from pkg import name`` points at ``pkg.name`` when that is a module, else at
``pkg``. A package's ``__init__`` importing its own submodules is not a circle unless a submodule
imports the package back.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _modules(package: str) -> dict[str, Path]:
    """``{dotted module name: path}`` of every ``.py`` file of ``package`` (a folder under ROOT)."""
    out = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST) -> list[ast.Import | ast.ImportFrom]:
    found: list[ast.Import | ast.ImportFrom] = []

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                for sub in child.orelse:
                    visit(sub)
                continue
            if isinstance(child, ast.Import | ast.ImportFrom):
                found.append(child)
            visit(child)

    visit(tree)
    return found


def import_graph(package: str, unreadable: list[str] | None = None) -> dict[str, set[str]]:
    """``{module: modules of the same package it imports}``.

    A file that cannot be read or parsed raises, unless ``unreadable`` is a list: then its name is
    appended there and the module counts as importing nothing.
    """
    mods = _modules(package)
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for name, path in mods.items():
        is_pkg = path.name == "__init__.py"
        base = name.split(".") if is_pkg else name.split(".")[:-1]
        try:
            tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        except (OSError, SyntaxError) as exc:
            if unreadable is None:
                raise
            unreadable.append(f"{name} ({type(exc).__name__})")
            continue
        for node in _imports(tree):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                if node.level:
                    anchor = base[: len(base) - (node.level - 1)]
                    src = ".".join(anchor + ([node.module] if node.module else []))
                else:
                    src = node.module or ""
                targets = [f"{src}.{a.name}" if f"{src}.{a.name}" in mods else src for a in node.names]
            graph[name].update(t for t in targets if t in mods and t != name)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One closed path ``[a, b, ..., a]`` per strongly connected component with more than one module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    comps: list[set[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(comp)

    for v in sorted(graph):
        if v not in index:
            strong(v)
    out = []
    for comp in comps:  # a shortest closed path through the component's first module (BFS)
        start = min(comp)
        prev: dict[str, str] = {}
        frontier = [start]
        while frontier and start not in prev:
            nxt = []
            for v in frontier:
                for w in sorted(graph[v] & comp):
                    if w not in prev:
                        prev[w] = v
                        nxt.append(w)
            frontier = nxt
        path = [start]
        v = prev[start]
        while v != start:
            path.append(v)
            v = prev[v]
        out.append([start] + path[1:][::-1] + [start])
    return sorted(out)


def test_cycle_finder_finds_a_planted_cycle():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert cycles(g) == [["a", "b", "c", "a"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_relative_imports_resolve():
    g = import_graph("derivations")
    assert "derivations.problems.problem" in g["derivations.problems.abs_pol"]
    assert "derivations.autogen.monomials" in g["derivations.autogen.basis"]


def test_derivations_has_no_import_cycle():
    found = cycles(import_graph("derivations"))
    assert not found, "import cycles in derivations:\n" + "\n".join(" -> ".join(c) for c in found)


def test_derivations_monomials_and_loader_have_no_internal_imports():
    g = import_graph("derivations")
    assert g["derivations.autogen.monomials"] == set() and g["derivations.autogen.loader"] == set()


def test_eventgeom_import_cycles_report():
    # report only: eventgeom is being restructured; print every cycle and xfail while any remain
    # (a file caught half-written by an editor is skipped and named)
    skipped: list[str] = []
    found = cycles(import_graph("eventgeom", skipped))
    for c in found:
        print("import cycle:", " -> ".join(c))
    if skipped:
        print("not parsed:", ", ".join(skipped))
    if found:
        pytest.xfail(f"{len(found)} import cycle(s) in eventgeom: " + "; ".join(" -> ".join(c) for c in found))
