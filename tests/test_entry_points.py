"""Every user-error class of README's "Bad input and faults" table, through every entry point (issue
18): exit status 2 and exactly one line on stderr, no traceback, nothing built.  Each console
script is run as its ``[project.scripts]`` target (``acopfbench.app.main:cli``,
``acopfbench.app.solve:main``, ``acopfbench.app.discover:main``, ``acopfbench.app.build_data:main``,
``acopfbench.app.report:main``), in a subprocess where it is a Hydra app; the argparse tools in
process.  The network probes themselves (which file, which element): ``tests/test_bad_input.py``;
the settings probes: ``tests/test_settings.py``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import mlflow_store
from tests.test_bad_input import CASE22, CASE39, variant

REPO = Path(__file__).resolve().parents[1]

#: console script -> its target (pyproject.toml's [project.scripts])
SCRIPTS = {"acopfbench": ("acopfbench.app.main", "cli"), "acopfbench-solve": ("acopfbench.app.solve", "main"),
           "acopfbench-discover": ("acopfbench.app.discover", "main"),
           "acopfbench-build-data": ("acopfbench.app.build_data", "main"),
           "acopfbench-report": ("acopfbench.app.report", "main"),
           "acopfbench-export": ("acopfbench.app.export", "main")}


def script(name: str, *args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run console script ``name`` as installed: its target function, ``sys.argv[0]`` its name."""
    module, fn = SCRIPTS[name]
    code = f"import sys; sys.argv[0] = {name!r}; from {module} import {fn}; sys.exit({fn}())"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    env.pop("HYDRA_FULL_ERROR", None)
    return subprocess.run([sys.executable, "-c", code, *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


def one_line(p: subprocess.CompletedProcess, *words: str) -> str:
    assert p.returncode == 2, (p.returncode, p.stderr[-3000:])
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr[-3000:]
    assert "Traceback" not in p.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def test_pyproject_scripts_are_the_ones_tested():
    import tomllib
    scripts = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts == {k: f"{m}:{f}" for k, (m, f) in SCRIPTS.items()}


def _hydra_args(tmp_path: Path, tmp_path_factory) -> list[str]:
    return [f"hydra.run.dir={tmp_path / 'run'}", f"data.cache_dir={tmp_path / 'datasets'}",
            f"tracking.uri={mlflow_store(tmp_path_factory, tmp_path / 'mlflow.db')}"]


PROBE_WORDS = {
    "settings": ("model.lr=-1.0: expected a finite number > 0",),
    "added-typo": ("data.n_sampels=20: no such setting; did you mean data.n_samples?",),
    "override-typo": ("data.n_sample: no such setting; did you mean data.n_samples?",),
    "island": ("form an island", "no reference bus"),
}


# make test keeps one probe of each kind (the typos through acopfbench, the island through
# acopfbench-build-data); the others (the island inside an acopfbench run, after MLflow starts it:
# 10 s; the settings probes, 5 s each; the typos through build-data) are in make test-slow
FAST_PROBES = {("override-typo", "acopfbench"), ("island", "acopfbench-build-data")}  # the rest: make test-slow


@pytest.mark.parametrize("probe, words, name", [
    pytest.param(probe, words, name, marks=[] if (probe, name) in FAST_PROBES else [pytest.mark.slow])
    for probe, words in PROBE_WORDS.items() for name in ("acopfbench", "acopfbench-build-data")])
def test_hydra_apps_exit_2_with_one_line(tmp_path, tmp_path_factory, name, probe, words):
    island = variant(tmp_path, CASE22, "mpc.branch([11 22],11) = 0;", name="island.m")
    args = {"settings": ["case=118", "model.lr=-1"], "added-typo": ["case=118", "++data.n_sampels=20"],
            "override-typo": ["case=118", "data.n_sample=20"], "island": [f"case={island}"]}[probe]
    p = script(name, *args, *_hydra_args(tmp_path, tmp_path_factory), cwd=tmp_path)
    one_line(p, *words)
    assert not (tmp_path / "datasets").exists()  # refused before any dataset folder was made


@pytest.mark.parametrize("args, words", [
    (["report.level=1.5"], ("acopfbench-report: error: report.level=1.5: expected a finite number in (0, 1)",)),
    pytest.param(["report.level=-0.5"], ("report.level=-0.5",), marks=pytest.mark.slow),  # 2.3 s each: make test-slow
    (["report.outdir=x"], ("report.outdir: no such setting; did you mean report.out_dir?",)),
    pytest.param(["++report.n_bot=5"], ("report.n_bot=5: no such setting; did you mean report.n_boot?",),
                 marks=pytest.mark.slow),
    pytest.param(["report.experiment=nope"], ("no MLflow store at sqlite:///", "(no such file)"),
                 marks=pytest.mark.slow),
])
def test_report_exits_2_with_one_line(tmp_path, args, words):
    p = script("acopfbench-report", *args, f"tracking.uri=sqlite:///{tmp_path / 'mlflow.db'}",
               f"report.out_dir={tmp_path / 'out'}", cwd=tmp_path)
    one_line(p, *words)
    assert not (tmp_path / "out" / "REPORT.md").exists() and not (tmp_path / "mlflow.db").exists()


@pytest.mark.parametrize("module", ["acopfbench.app.solve", "acopfbench.app.discover"])
@pytest.mark.parametrize("probe", ["usage", "island", "ncost", "unknown"])
def test_argparse_tools_exit_2_with_one_line(tmp_path, capsys, module, probe):
    import importlib
    main = importlib.import_module(module).main
    files = {"island": variant(tmp_path, CASE22, "mpc.branch([11 12],11) = 0;", name="island.m"),
             "ncost": variant(tmp_path, CASE39, "mpc.gencost(1,4) = 1e15;", name="ncost.m")}
    argv = {"usage": ["22", "--seed", "-1"], "unknown": ["no_such_case"]}.get(probe, [str(files.get(probe))])
    try:
        rc = main(argv + ["--json"])
    except SystemExit as exc:  # argparse's usage error
        rc = exc.code
    out, err = capsys.readouterr()
    assert rc == 2 and out == "", (rc, out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert {"usage": "'-1': expected an integer >= 0", "island": "is an island", "ncost": "NCOST = 1e+15",
            "unknown": "unknown case 'no_such_case'"}[probe] in lines[0], lines[0]


def test_solve_warns_on_a_negative_rating_and_prints_strict_json(tmp_path):
    neg = variant(tmp_path, CASE22, "mpc.branch(1,6) = -50;", name="neg.m")
    p = script("acopfbench-solve", str(neg), "--json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert p.stderr.strip().splitlines() == [
        f"warning: {neg}:57: mpc.branch row 1 (bus 1 - bus 2), column RATE_A = -50: a negative rating, read as "
        f"MATPOWER reads it, the limit |RATE_A| = 50 MVA"]

    def no_constants(c):
        raise AssertionError(f"{c} is not JSON")

    out = json.loads(p.stdout, parse_constant=no_constants)
    assert out["status"] == "Solve_Succeeded" and out["objective"] == pytest.approx(4540.38, abs=0.01)
    assert out["warnings"] and out["source"] == str(neg)


def test_solve_takes_the_users_file_over_the_bundled_name(tmp_path):
    variant(tmp_path, CASE22, "mpc.bus(:,3) = 0.5*mpc.bus(:,3);\nmpc.bus(:,4) = 0.5*mpc.bus(:,4);",
            name="case22loop.m")
    p = script("acopfbench-solve", "case22loop.m", "--json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["source"] == "case22loop.m" and out["objective"] < 0.6 * 4538.8


# ------------------------------------------------------------------------------------------------
# python -m acopfbench.<command>, and the thread setting of every entry point
# ------------------------------------------------------------------------------------------------

#: what each ``python -m acopfbench.<command> --help`` prints (the Hydra apps: Hydra's help, 2-3 s each)
HELP_WORDS = {"solve": "usage: acopfbench-solve", "discover": "usage: acopfbench-discover",
              "build_data": "powered by Hydra", "export": "powered by Hydra", "report": "powered by Hydra",
              "atlas": "python -m acopfbench.atlas", "main_job": "usage: python -m acopfbench.main_job"}


def test_every_command_has_its_help_words():
    from acopfbench import COMMANDS
    assert set(HELP_WORDS) == set(COMMANDS)


@pytest.mark.parametrize("name", [n if n not in ("build_data", "export", "report") else
                                  pytest.param(n, marks=pytest.mark.slow) for n in HELP_WORDS])
def test_python_m_command_help(tmp_path, name):
    """``python -m acopfbench.<command> --help`` runs the app module's main (the module
    ``acopfbench/<command>.py``), prints its help, exits 0 and writes nothing."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    env.pop("OMP_NUM_THREADS", None)
    p = subprocess.run([sys.executable, "-m", f"acopfbench.{name}", "--help"], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-3000:]
    assert HELP_WORDS[name] in p.stdout, p.stdout[:500]
    assert not any(tmp_path.iterdir())


#: every entry function: the console scripts' targets, the ``python -m`` mains, the Hydra task
#: functions (which a launcher's worker process runs)
ENTRY_FUNCTIONS = [("acopfbench.app.main", "cli"), ("acopfbench.app.main", "main"),
                   ("acopfbench.app.solve", "main"), ("acopfbench.app.discover", "main"),
                   ("acopfbench.app.build_data", "main"), ("acopfbench.app.build_data", "_main"),
                   ("acopfbench.app.export", "main"), ("acopfbench.app.report", "main"),
                   ("acopfbench.app.atlas", "main"), ("acopfbench.app.main_job", "main")]


def test_every_entry_point_sets_one_thread_first():
    """Importing acopfbench sets no thread count: each entry function's first statement does
    (:func:`acopfbench.core.threads.one_thread_per_process`), before anything loads casadi."""
    import ast
    from acopfbench import COMMANDS
    listed = {(m, f) for m, f in ENTRY_FUNCTIONS}
    assert set(SCRIPTS.values()) <= listed and {(m, "main") for m in COMMANDS.values()} <= listed
    for module, fn in ENTRY_FUNCTIONS:
        tree = ast.parse((REPO / (module.replace(".", "/") + ".py")).read_text())
        node = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == fn)
        body = node.body[1:] if ast.get_docstring(node) else node.body
        first = body[0]
        assert (isinstance(first, ast.Expr) and isinstance(first.value, ast.Call)
                and getattr(first.value.func, "id", None) == "one_thread_per_process"), f"{module}.{fn}"


def test_an_entry_point_sets_one_thread(monkeypatch, capsys):
    from acopfbench.app import solve
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    with pytest.raises(SystemExit) as exc:
        solve.main(["--help"])
    assert exc.value.code == 0 and os.environ["OMP_NUM_THREADS"] == "1"
    monkeypatch.setenv("OMP_NUM_THREADS", "3")  # the user's own setting is kept
    with pytest.raises(SystemExit):
        solve.main(["--help"])
    assert os.environ["OMP_NUM_THREADS"] == "3"


def test_importing_the_entry_points_loads_no_solver():
    """The app modules and the command modules import no casadi, numpy or torch at module level, so
    that the thread setting at the top of their main comes before those libraries read it; and
    importing them, or a module of the layers, sets nothing."""
    from acopfbench import COMMANDS
    mods = ["acopfbench", "acopfbench.__main__", *(f"acopfbench.{c}" for c in COMMANDS), *COMMANDS.values(),
            "acopfbench.app.main"]
    code = (f"import importlib, os, sys\nfor m in {mods!r}: importlib.import_module(m)\n"
            "print(sorted(k for k in ('casadi', 'numpy', 'torch') if k in sys.modules))\n"
            "import acopfbench.data.spec\nprint(os.environ.get('OMP_NUM_THREADS'))\n")
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    env.pop("OMP_NUM_THREADS", None)
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-3000:]
    assert p.stdout.split("\n")[:2] == ["[]", "None"], p.stdout
