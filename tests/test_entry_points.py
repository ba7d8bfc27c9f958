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
FAST_PROBES = {("added-typo", "acopfbench"), ("override-typo", "acopfbench"), ("island", "acopfbench-build-data")}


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
