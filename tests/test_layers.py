"""One way of importing: the package's layers, written once here (:data:`LAYERS`, bottom to top), and
the rules every module's imports must keep.

A module may import from its own layer and the layers below it, never from a layer above (the root
package ``acopfbench`` and its modules, ``__main__`` and the ``python -m acopfbench.<command>``
modules, sit above every layer: a layer's module imports nothing from them, not even
``__version__``); and no two modules import each other through any chain.  Every import counts: at module level, inside
functions (a deferred import is still a dependency), and under ``if TYPE_CHECKING:`` (a type-hint
cycle is still a cycle of the design).  The tests at the bottom show the checks catch what they
must: a planted upward import, a planted import of the root package and a planted type-hint cycle.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PKG = REPO / "acopfbench"

#: The layers, bottom to top: each may import only from itself and the ones before it.
LAYERS = ("core", "grid", "opf", "certify", "discovery", "data", "learning", "tracking", "reporting", "bench",
          "app")
#: The level of the root package and its own modules, above every layer.
ROOT = len(LAYERS)


def modules(pkg: Path = PKG) -> dict[str, Path]:
    """Every module of the package by dotted name (a package by its ``__init__``)."""
    out = {}
    for p in sorted(pkg.rglob("*.py")):
        parts = list(p.relative_to(pkg.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def imports_of(name: str, source: str, is_pkg: bool, known: set[str]) -> set[str]:
    """The package modules that module ``name`` (source text ``source``) imports, anywhere in it."""
    tree = ast.parse(source)
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                root = base[: len(base) - node.level + 1]
                mod = ".".join(root + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            found.add(mod)
            found.update(f"{mod}.{a.name}" for a in node.names)  # from pkg import submodule
    # a name taken from the root package itself (``from acopfbench import __version__``) is an
    # import of it, although every module's import loads it first
    top = {m for m in found if m == PKG.name}
    # importing a.b.c imports a and a.b first; the packages enclosing ``name`` are already loading
    own = {".".join(name.split(".")[:k]) for k in range(1, name.count(".") + 1)}
    for m in list(found):
        parts = m.split(".")
        found.update(".".join(parts[:k]) for k in range(1, len(parts)))
    return {m for m in found if m in known and m != name and (m not in own or m in top)}


def import_graph(mods: dict[str, Path] | None = None, extra: dict[str, str] | None = None) -> dict[str, set[str]]:
    """Module -> the package modules it imports; ``extra`` adds or replaces modules by source text."""
    mods = modules() if mods is None else mods
    sources = {n: (p.read_text(), p.name == "__init__.py") for n, p in mods.items()}
    for n, text in (extra or {}).items():
        sources[n] = (text, False)
    known = set(sources)
    return {n: imports_of(n, text, is_pkg, known) for n, (text, is_pkg) in sources.items()}


def layer_of(name: str) -> int | None:
    """The index of the layer module ``name`` belongs to; :data:`ROOT` for the root package and its
    own modules (``__main__``, the command modules: above every layer); None outside the package."""
    parts = name.split(".")
    if parts[0] != PKG.name:
        return None
    return LAYERS.index(parts[1]) if len(parts) > 2 or (len(parts) > 1 and parts[1] in LAYERS) else ROOT


def level_name(level: int) -> str:
    return LAYERS[level] if level < ROOT else "root"


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    """Every import from a lower layer into a higher one, as ``a -> b``."""
    bad = []
    for a, deps in sorted(graph.items()):
        la = layer_of(a)
        for b in sorted(deps):
            lb = layer_of(b)
            if la is not None and lb is not None and lb > la:
                bad.append(f"{a} ({level_name(la)}) -> {b} ({level_name(lb)})")
    return bad


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle (a list of modules, first == last), or None."""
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


def test_every_subpackage_is_a_layer():
    subs = sorted(p.name for p in PKG.iterdir() if p.is_dir() and (p / "__init__.py").is_file())
    assert subs == sorted(LAYERS)
    loose = sorted(p.name for p in PKG.iterdir() if p.suffix == ".py")
    from acopfbench import COMMANDS
    commands = [f"{name}.py" for name in COMMANDS]
    assert loose == sorted(["__init__.py", "__main__.py", *commands]), f"modules outside the layers: {loose}"


def test_the_command_modules_only_run_their_app_module():
    """``acopfbench/<command>.py`` (for ``python -m acopfbench.<command>``) imports its app module
    and nothing else; the root package imports only the version from below."""
    from acopfbench import COMMANDS
    g = import_graph()
    for name, target in COMMANDS.items():
        assert g[f"acopfbench.{name}"] == {target, "acopfbench.app"}, name
    assert g["acopfbench"] == {"acopfbench.core", "acopfbench.core.versions"}


@pytest.mark.parametrize("layer", LAYERS)
def test_layer_docstring_says_what_it_may_import(layer):
    doc = ast.get_docstring(ast.parse((PKG / layer / "__init__.py").read_text())) or ""
    assert "May import" in doc, f"acopfbench/{layer}/__init__.py: its docstring says nothing of its imports"


def test_no_import_from_a_higher_layer():
    bad = upward_imports(import_graph())
    assert not bad, "imports from a higher layer:\n" + "\n".join(bad)


def test_no_import_cycle():
    cycle = find_cycle(import_graph())
    assert cycle is None, " -> ".join(cycle)


def test_the_graph_sees_every_kind_of_import():
    g = import_graph(extra={
        "acopfbench.opf.probe": "from acopfbench.grid.network import Network\n"
                                "def f():\n    from ..core import errors\n"
                                "from typing import TYPE_CHECKING\n"
                                "if TYPE_CHECKING:\n    from acopfbench.certify.proof import prove_bound\n"})
    assert {"acopfbench.grid.network", "acopfbench.core.errors", "acopfbench.certify.proof"} <= g["acopfbench.opf.probe"]


def _probes(lines: list[str]) -> list[str]:
    """The lines of the planted modules (the package's own are test_no_import_from_a_higher_layer's)."""
    return [line for line in lines if ".probe" in line.split(" -> ")[0]]


def test_a_planted_upward_import_fails():
    """A deferred import of the application layer from the solver layer is caught."""
    g = import_graph(extra={"acopfbench.opf.probe": "def f():\n    from acopfbench.app.cli import with_case\n"})
    assert _probes(upward_imports(g)) == ["acopfbench.opf.probe (opf) -> acopfbench.app (app)",
                                 "acopfbench.opf.probe (opf) -> acopfbench.app.cli (app)"]


def test_a_planted_import_of_the_root_package_fails():
    """The root package is above every layer: a layer's module may not take ``__version__`` from it."""
    g = import_graph(extra={"acopfbench.core.probe": "from acopfbench import __version__\n",
                            "acopfbench.data.probe": "def f():\n    import acopfbench.solve\n"})
    assert _probes(upward_imports(g)) == ["acopfbench.core.probe (core) -> acopfbench (root)",
                                 "acopfbench.data.probe (data) -> acopfbench.solve (root)"]


def test_a_planted_type_hint_cycle_fails():
    """Two modules of one layer that import each other only for type hints form a cycle."""
    hint = "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from acopfbench.data.{} import X\n"
    g = import_graph(extra={"acopfbench.data.probe_a": hint.format("probe_b"),
                            "acopfbench.data.probe_b": hint.format("probe_a")})
    assert find_cycle(g) == ["acopfbench.data.probe_a", "acopfbench.data.probe_b", "acopfbench.data.probe_a"]
    assert not _probes(upward_imports(g))
