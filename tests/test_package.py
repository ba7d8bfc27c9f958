"""Tests of the package's shape (STYLE.md): no import cycle among the modules of acopfbench/, no
module over 400 lines, and no absolute path of one machine in the package or the tests."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PKG = REPO / "acopfbench"
MAX_LINES = 400


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(PKG.rglob("*.py")):
        rel = p.relative_to(REPO).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or \
        (isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The package modules that ``name`` imports anywhere: at module level and inside functions (a
    deferred import is still a dependency; a cycle through one is a cycle of the design), except
    under ``if TYPE_CHECKING:``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    is_pkg = path.name == "__init__.py"
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    skip = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If) and _is_type_checking(node)
            for n in ast.walk(node)}
    found: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                root = base[: len(base) - node.level + 1]
                mod = ".".join(root + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            found.add(mod)
            found.update(f"{mod}.{a.name}" for a in node.names)  # from . import x (a submodule)
    # importing a.b.c runs the package a.b first: an edge to every enclosing package, except the
    # packages that enclose ``name`` itself (those are already being imported)
    own = {".".join(name.split(".")[:k]) for k in range(1, name.count(".") + 1)}
    for m in list(found):
        parts = m.split(".")
        found.update(".".join(parts[:k]) for k in range(1, len(parts)))
    return {m for m in found if m in known and m != name and m not in own}


def import_graph() -> dict[str, set[str]]:
    mods = _modules()
    known = set(mods)
    return {name: _imports(name, path, known) for name, path in mods.items()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle (as a list of modules, first == last), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def dfs(u):
        state[u] = 1
        stack.append(u)
        for v in sorted(graph.get(u, ())):
            if state.get(v) == 1:
                return stack[stack.index(v):] + [v]
            if v not in state:
                c = dfs(v)
                if c:
                    return c
        stack.pop()
        state[u] = 2
        return None

    for u in sorted(graph):
        if u not in state:
            c = dfs(u)
            if c:
                return c
    return None


def test_cycle_finder_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_import_graph_sees_relative_imports():
    g = import_graph()
    assert "acopfbench.grid.network" in g["acopfbench.opf.acopf"] or "acopfbench.opf.formulation" in g["acopfbench.opf.acopf"]


def test_no_import_cycle_in_the_package():
    cycle = find_cycle(import_graph())
    assert cycle is None, " -> ".join(cycle)


@pytest.mark.parametrize("name", sorted(_modules()))
def test_no_module_over_400_lines(name):
    n = len(_modules()[name].read_text().splitlines())
    assert n <= MAX_LINES, f"{name}: {n} lines (at most {MAX_LINES}: split it by concept)"


_ABSOLUTE = re.compile(r"""["'`(\s](/work/|/home/|/root/|/Users/|/mnt/|[A-Z]:\\\\)""")


@pytest.mark.parametrize("folder", ["acopfbench", "tests", "benchmarks"])
def test_no_absolute_machine_path(folder):
    here = Path(__file__).resolve()
    bad = []
    for p in sorted((REPO / folder).rglob("*.py")):
        if p.resolve() == here:
            continue
        for k, line in enumerate(p.read_text().splitlines(), 1):
            if _ABSOLUTE.search(line):
                bad.append(f"{p.relative_to(REPO)}:{k}: {line.strip()[:100]}")
    assert not bad, "absolute machine paths:\n" + "\n".join(bad)
