"""Tests of the example plugin examples/acopfbench-nn (the nearest-neighbour start): in-process
through the harness (its metadata on sys.path), and, slow, for real: acopfbench's wheel and the
plugin pip-installed into a fresh venv, swept beside a built-in method from a folder outside the
source tree, then uninstalled (Must show of issue 21)."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_dir

from acopfbench.app.schema import register
from tests.conftest import shared_cache
from acopfbench.bench.experiment import run

register()

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory):
    return shared_cache(tmp_path_factory)  # the session's, shared by every worker (tests/conftest.py)


def _cfg(cache_dir, *extra):
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return compose("config", overrides=["method=knn", "case=22", "data.n_samples=100",
                                            "data.certificate=false", "tracking.enabled=false",
                                            f"data.cache_dir={cache_dir}", "parallel.n_jobs=1", "progress=false",
                                            *extra])


@pytest.mark.slow  # 3.4 s: in make test-slow (make test under 3 minutes on a 2.0 GHz machine)
def test_knn_starts_from_the_closest_training_label(nn_plugin, cache_dir, tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(nn_plugin))
    m = run(_cfg(cache_dir), tmp_path / "k1", progress=False)
    assert m["n_test"] == 10 and m["train_k"] == 1.0
    assert m["convergence_rate"] == 1.0 and m["global_rate"] == 1.0  # global labels (local_frac 0)
    assert m["ipopt_iter_median"] < m["flat_ipopt_iter_median"]  # a neighbouring optimum beats the flat start
    df = pd.read_parquet(tmp_path / "k1" / "instances.parquet")
    assert (df.start_kind == "knn").all() and not df.fallback.any()
    m3 = run(_cfg(cache_dir, "method.params.k=3", "method.params.start=near"), tmp_path / "k3", progress=False)
    assert m3["train_k"] == 3.0 and math.isfinite(m3["cost_ratio_mean"])
    assert json.loads(pd.read_parquet(tmp_path / "k3" / "instances.parquet").start_options.iloc[0])["mu_init"] == 1e-4


def test_knn_follows_local_labels(nn_plugin, cache_dir, tmp_path, monkeypatch):
    """With every training label local, the closest label is a local optimum, and IPOPT stays there:
    the baseline a label-robust method has to beat."""
    monkeypatch.syspath_prepend(str(nn_plugin))
    m = run(_cfg(cache_dir, "local_frac=1.0"), tmp_path, progress=False)
    assert m["global_rate"] <= 0.1 and m["cost_ratio_mean"] > 1.2


def _sh(cmd, cwd, env, timeout=1200):
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    return out


@pytest.mark.slow
def test_the_example_plugin_installed_into_a_fresh_venv(tmp_path):
    """The wheel of acopfbench and the example plugin installed into a fresh venv; from a folder
    outside the source tree ``acopfbench -m method=knn,lagrangian case=22
    data.n_samples=200`` finishes both jobs and the plugin's run records its package and version;
    uninstalled, ``method=knn`` is a clear error listing the known methods (exit 2)."""
    venv, src, work = tmp_path / "venv", tmp_path / "src", tmp_path / "elsewhere"
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(".venv", "runs", ".git", "build", "*.egg-info",
                                                             "__pycache__", ".pytest_cache"))
    work.mkdir()
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    env.pop("PYTHONPATH", None)
    assert _sh([sys.executable, "-m", "venv", str(venv)], tmp_path, env).returncode == 0
    py = str(venv / "bin" / "python")
    for step in (["-m", "pip", "install", "--quiet", "torch==2.13.0"],  # the CPU wheel first (see .ci/check-wheel)
                 ["-m", "pip", "wheel", "--quiet", "--no-deps", "-w", str(tmp_path / "dist"), str(src)]):
        out = _sh([py, *step], tmp_path, env)
        assert out.returncode == 0, out.stderr[-3000:]
    wheel = next((tmp_path / "dist").glob("acopfbench-*.whl"))
    for step in (["-m", "pip", "install", "--quiet", str(wheel)],
                 ["-m", "pip", "install", "--quiet", str(src / "examples" / "acopfbench-nn")]):
        out = _sh([py, *step], tmp_path, env)
        assert out.returncode == 0, out.stderr[-3000:]
    cli = str(venv / "bin" / "acopfbench")
    out = _sh([cli, "-m", "method=knn,lagrangian", "case=22", "data.n_samples=200"], work, env)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "2 of 2 jobs finished" in out.stdout, out.stdout[-3000:]
    read = ("import json; from mlflow.tracking import MlflowClient as C; c = C('sqlite:///runs/mlflow.db'); "
            "e = c.get_experiment_by_name('acopfbench'); print(json.dumps({r.data.params['method']: "
            "[r.info.status, r.data.params['method_package'], r.data.params['method_package_version']] "
            "for r in c.search_runs([e.experiment_id]) if 'method' in r.data.params}))")
    got = json.loads(_sh([py, "-c", read], work, env).stdout)
    assert got == {"knn": ["FINISHED", "acopfbench-nn", "0.1.0"],
                   "lagrangian": ["FINISHED", "acopfbench", "0.1.0"]}
    assert _sh([py, "-m", "pip", "uninstall", "--quiet", "-y", "acopfbench-nn"], work, env).returncode == 0
    out = _sh([cli, "method=knn", "case=22"], work, env)
    assert out.returncode == 2
    line = out.stderr.strip().splitlines()
    assert len(line) == 1 and "unknown method 'knn'; known methods: baker2020" in line[0], out.stderr
    assert np.all([m in line[0] for m in ("label_free", "lagrangian", "flat")])
