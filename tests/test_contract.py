"""Tests of acopfbench/bench/contract.py: a method that breaks the method contract (a start of the
wrong shape, too few starts, NaN in a start, an exception, IPOPT or the test labels in predict)
fails its run with one line naming the method and its plugin package; in a sweep that run is
FAILED in MLflow and the other jobs finish.  The methods are the test plugin
tests/plugins/acopfbench_broken, installed by tests/conftest.py's ``broken_plugin``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from mlflow.tracking import MlflowClient

from acopfbench.app.schema import register
from tests.conftest import shared_cache
from acopfbench.bench.experiment import run
from acopfbench.core.errors import ConfigError, InputError, MethodContractError, MethodError

register()

REPO = Path(__file__).resolve().parents[1]
CONF_DIR = REPO / "conf"


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory):
    return shared_cache(tmp_path_factory)  # the session's, shared by every worker (tests/conftest.py)


@pytest.fixture
def plugin_on_path(broken_plugin, monkeypatch):
    monkeypatch.syspath_prepend(str(broken_plugin))
    return broken_plugin


def _cfg(cache_dir, method, *extra):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=[f"method={method}", "case=22", "data.n_samples=40", "data.certificate=false",
                                            "tracking.enabled=false", f"data.cache_dir={cache_dir}", "parallel.n_jobs=1",
                                            "model.device=cpu", "progress=false", *extra])


@pytest.mark.parametrize("method, error, says", [
    pytest.param("wrong_shape", MethodContractError, "the start of test load 0 has x0 of 65 entries, expected 66",
                 marks=pytest.mark.slow),  # also in the slow sweep test below; in make test-slow to keep make test under 3 min
    ("too_few", MethodContractError, "predict returned 3 starts for 4 test loads"),
    ("nan_start", MethodContractError, "the start of test load 2 has NaN or inf in x0 (positions [3])"),
    ("raises", MethodError, "failed in fit: RuntimeError: boom in fit"),
    ("calls_ipopt", MethodContractError, "broke the contract in predict: it called IPOPT (ACOPF) on a test load"),
    ("reads_labels", MethodError, "failed in predict: KeyError: 'vm'"),
])
def test_a_broken_method_fails_its_run_naming_it(plugin_on_path, cache_dir, tmp_path, method, error, says):
    with pytest.raises(error) as ei:
        run(_cfg(cache_dir, method), tmp_path, progress=False)
    msg = str(ei.value)
    assert isinstance(ei.value, InputError)
    assert "\n" not in msg
    assert msg.startswith(f"method '{method}' (plugin acopfbench-broken 0.3.0) ")
    assert says in msg, msg
    assert not (tmp_path / "metrics.json").exists()


def test_the_original_exception_is_chained(plugin_on_path, cache_dir, tmp_path):
    with pytest.raises(MethodError) as ei:
        run(_cfg(cache_dir, "raises"), tmp_path, progress=False)
    assert isinstance(ei.value.__cause__, RuntimeError)


def test_plugin_params_are_checked_against_its_defaults(plugin_on_path, cache_dir, tmp_path):
    m = run(_cfg(cache_dir, "with_params"), tmp_path / "ok", progress=False)
    assert m["train_k"] == 2.0  # its config's params.k, over the class's default 1
    with pytest.raises(ConfigError, match=r"method.params.kk: method 'with_params' \(plugin acopfbench-broken 0.3.0\) "
                                          r"has no parameter 'kk'; its parameters: k"):
        run(_cfg(cache_dir, "with_params", "+method.params.kk=3"), tmp_path / "typo", progress=False)


@pytest.mark.slow
def test_a_sweep_with_broken_methods_goes_on_and_records_them_failed(broken_plugin, cache_dir, tmp_path):
    """Must show: a start of the wrong shape and a method that raises each give a FAILED run with a
    one-line reason naming the method; the sweep's other job finishes."""
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": f"{broken_plugin}{os.pathsep}{REPO}"}
    out = subprocess.run([sys.executable, "-m", "acopfbench", "-m", "method=wrong_shape,raises,flat", "case=22",
                          "data.n_samples=40", "data.certificate=false", f"data.cache_dir={cache_dir}",
                          f"tracking.uri={uri}", f"hydra.sweep.dir={tmp_path / 'sweep'}", "parallel.n_jobs=1"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    # the sweep goes on past its failed jobs, then says so: exit 1 and the count (README, "Sweeps that report")
    assert out.returncode == 1, out.stderr[-3000:]
    assert out.stderr.strip().splitlines()[-1].startswith("acopfbench: 2 of 3 jobs of the sweep did not finish "
                                                          "(2 FAILED, 0 KILLED;"), out.stderr[-3000:]
    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name("acopfbench")
    runs = {r.data.tags.get("method"): r for r in client.search_runs([exp.experiment_id])
            if r.data.tags.get("acopfbench.kind") == "job"}
    assert set(runs) == {"wrong_shape", "raises", "flat"}
    assert runs["flat"].info.status == "FINISHED"
    for m, says in (("wrong_shape", "has x0 of 65 entries, expected 66"), ("raises", "RuntimeError: boom in fit")):
        r = runs[m]
        assert r.info.status == "FAILED"
        tag = r.data.tags["error"]
        assert "\n" not in tag and f"method '{m}' (plugin acopfbench-broken 0.3.0)" in tag and says in tag, tag
        assert r.data.params["method_package"] == "acopfbench-broken"
        assert r.data.params["method_package_version"] == "0.3.0"
        line = [ln for ln in out.stderr.splitlines() if f"-{m}-" in ln and "FAILED" in ln]
        assert len(line) == 1 and f"method '{m}'" in line[0], out.stderr[-3000:]
    assert runs["flat"].data.params["method_package"] == "acopfbench"
