"""Tests of the package's shape (STYLE.md): no import cycle among the modules of acopfbench/, no
module over 400 lines, no function over 80, and no absolute path of one machine in the package or
the tests (the layers' import rules: tests/test_layers.py)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from tests.test_layers import find_cycle, import_graph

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


MAX_FUNCTION_LINES = 80


@pytest.mark.parametrize("name", sorted(_modules()))
def test_no_function_over_80_lines(name):
    tree = ast.parse(_modules()[name].read_text())
    long = [f"{n.name} ({n.end_lineno - n.lineno + 1} lines, line {n.lineno})" for n in ast.walk(tree)
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.end_lineno - n.lineno + 1 > MAX_FUNCTION_LINES]
    assert not long, f"{name}: functions over {MAX_FUNCTION_LINES} lines: {', '.join(long)}"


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


def test_the_version_is_written_once_and_matches_pyproject():
    import tomllib

    import acopfbench
    from acopfbench.core import versions
    assert acopfbench.__version__ is versions.__version__
    assert versions.__version__ == tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]


@pytest.mark.slow  # a subprocess importing all of the package's modules (4-5 s): in make test-slow
def test_importing_any_module_sets_no_thread_count():
    """No module sets anything at import (the entry points set one thread per process,
    :mod:`acopfbench.core.threads`): all of them imported, ``OMP_NUM_THREADS`` is still unset."""
    import os
    import subprocess
    import sys
    names = sorted(n for n in _modules() if not n.endswith("__main__"))
    code = (f"import importlib, os\nfor m in {names!r}: importlib.import_module(m)\n"
            "print(os.environ.get('OMP_NUM_THREADS'))\n")
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    env.pop("OMP_NUM_THREADS", None)
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    assert p.stdout.strip() == "None"
