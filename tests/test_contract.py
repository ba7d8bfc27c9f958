"""Tests of acopfbench/bench/contract.py: a method that breaks the method contract (a start of the
wrong shape, too few starts, NaN in a start, an exception, IPOPT or the test labels in predict;
sys.exit or a KeyboardInterrupt without a signal; more time than method.timeout_s) fails its run
with one line naming the method and its plugin package; in a sweep that run is FAILED in MLflow
and the other jobs finish.  The methods are the test plugin
tests/plugins/acopfbench_broken, installed by tests/conftest.py's ``broken_plugin``."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import time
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


# ------------------------------------------------------------------------------------------------
# a method that ends the process or never returns (issue 26): a failure of its own run, never the
# end of a sweep
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("extra, says", [
    ((), "failed in fit: it called sys.exit(0) (SystemExit); a method must raise an exception, not end the process"),
    (("+method.params.code=null",), "failed in fit: it called sys.exit() (SystemExit)"),
    (("+method.params.code=3",), "failed in fit: it called sys.exit(3) (SystemExit)"),
])
def test_a_method_that_calls_sys_exit_fails_its_run(plugin_on_path, cache_dir, tmp_path, extra, says):
    with pytest.raises(MethodError) as ei:
        run(_cfg(cache_dir, "exits", *extra), tmp_path, progress=False)
    msg = str(ei.value)
    assert msg.startswith("method 'exits' (plugin acopfbench-broken 0.3.0) ") and says in msg, msg
    assert isinstance(ei.value.__cause__, SystemExit)


def test_a_keyboard_interrupt_without_a_signal_is_the_methods_failure(plugin_on_path, cache_dir, tmp_path):
    from acopfbench.core.progress import install_signal_handlers
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        install_signal_handlers()  # as every tracked run does: a real signal would be recorded
        try:
            run(_cfg(cache_dir, "interrupts"), tmp_path, progress=False)
        except MethodError as exc:
            assert str(exc) == ("method 'interrupts' (plugin acopfbench-broken 0.3.0) failed in predict: it raised "
                                "KeyboardInterrupt, though no SIGINT or SIGTERM was received")
        except BaseException as exc:  # a KeyboardInterrupt let through would stop pytest itself
            pytest.fail(f"{type(exc).__name__} escaped the run")
        else:
            pytest.fail("the run did not fail")
    finally:
        for s, h in saved.items():
            signal.signal(s, h)


def test_a_real_signal_inside_a_method_stays_an_interrupt(monkeypatch):
    """What the method raised after a SIGINT/SIGTERM came is the signal's (the run ends KILLED);
    without acopfbench's handlers a KeyboardInterrupt cannot be told from Ctrl-C and passes as it is."""
    from acopfbench.bench.contract import calling
    from acopfbench.core import progress

    def raises(exc):
        raise exc
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        with pytest.raises(KeyboardInterrupt) as ei:
            calling("flat", "fit", raises, KeyboardInterrupt())
        assert type(ei.value) is KeyboardInterrupt
        progress.install_signal_handlers()
        monkeypatch.setattr(progress, "_SIGNAL_RECEIVED", [signal.SIGTERM])
        for exc in (KeyboardInterrupt(), SystemExit(0), progress.Interrupted(signal.SIGTERM)):
            with pytest.raises(progress.Interrupted) as ei:
                calling("flat", "fit", raises, exc)
            assert ei.value.signum == signal.SIGTERM
    finally:
        for s, h in saved.items():
            signal.signal(s, h)


@pytest.mark.parametrize("method, extra, stage, seconds", [
    ("hangs", ("method.timeout_s=1",), "fit", 1.0),
    pytest.param("hangs", ("method.timeout_s=1", "+method.params.swallow=true"), "fit", 1.0,  # its `except Exception` does not hold it
                 marks=pytest.mark.slow),  # 1.5 s each: in make test-slow (make test under 3 minutes)
    # fit 0.7 s of the 1.2 s: predict gets what is left
    pytest.param("sleeps", ("method.timeout_s=1.2", "+method.params.fit_s=0.7", "+method.params.predict_s=1e9"),
                 "predict", 1.2, marks=pytest.mark.slow),
])
def test_a_method_past_its_time_limit_fails_naming_the_limit(plugin_on_path, cache_dir, tmp_path, method, extra,
                                                             stage, seconds):
    from acopfbench.bench.run_data import get_dataset, run_network
    from acopfbench.core.errors import MethodTimeoutError
    cfg = _cfg(cache_dir, method, *extra)
    get_dataset(cfg, run_network(cfg))  # the dataset built (or read) before the clock starts, whatever ran first
    alarm = signal.getsignal(signal.SIGALRM)
    t0 = time.perf_counter()
    with pytest.raises(MethodTimeoutError) as ei:
        run(cfg, tmp_path, progress=False)
    took = time.perf_counter() - t0
    assert str(ei.value) == (f"method '{method}' (plugin acopfbench-broken 0.3.0) exceeded "
                             f"method.timeout_s={seconds:g} s in {stage} (the limit on fit and predict together)")
    assert isinstance(ei.value, MethodError)
    assert seconds <= took < seconds + 8, took  # the dataset is cached: the rest is the network and the split
    assert signal.getsignal(signal.SIGALRM) == alarm and signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)


@pytest.mark.slow  # 10 s: in make test-slow (make test under 3 minutes on a 2.0 GHz machine)
def test_a_method_within_its_limit_runs_and_a_long_predict_says_it_still_runs(plugin_on_path, cache_dir, tmp_path,
                                                                              monkeypatch, caplog):
    from acopfbench.core import progress
    monkeypatch.setattr(progress, "INTERVAL_S", 0.1)
    with caplog.at_level(logging.INFO, logger="acopfbench.bench.experiment"):
        m = run(_cfg(cache_dir, "sleeps", "method.timeout_s=30", "+method.params.predict_s=0.5"), tmp_path, progress=False)
    assert m["predict_wall_time_s"] >= 0.5 and m["convergence_rate"] == 1.0
    beats = [r.getMessage() for r in caplog.records if "still running" in r.getMessage()]
    assert beats and all(b.startswith("predict sleeps: still running, elapsed ") for b in beats), beats
    assert beats[0].endswith(" (method.timeout_s=30 s for fit and predict)")
    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)


@pytest.mark.parametrize("value", ["0", "-1", "inf"])
def test_method_timeout_must_be_positive(plugin_on_path, cache_dir, tmp_path, value):
    # the value as given (an open method group keeps the integer 0 an integer)
    with pytest.raises(ConfigError, match=rf"^method.timeout_s={value}: expected a finite number > 0$"):
        run(_cfg(cache_dir, "flat", f"method.timeout_s={value}"), tmp_path, progress=False)
    assert not (tmp_path / "metrics.json").exists()


@pytest.mark.slow  # two CLI processes (about 20 s and 35 s): make test-slow, so that make test stays under 3 min
def test_sys_exit_in_a_method_exits_2_alone_and_does_not_end_a_sweep(broken_plugin, cache_dir, tmp_path):
    """Must show (issue 26): a plugin whose fit calls sys.exit(0): a single run exits 2 with one
    line naming the method; in a sweep with a hanging method (past method.timeout_s) and flat after
    it, flat runs, all three are in summary.csv as MLflow records them, and the sweep exits 1."""
    import pandas as pd
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": f"{broken_plugin}{os.pathsep}{REPO}"}
    common = ["case=22", "data.n_samples=40", "data.certificate=false", f"data.cache_dir={cache_dir}",
              f"tracking.uri={uri}", "parallel.n_jobs=1"]
    single = subprocess.run([sys.executable, "-m", "acopfbench", "method=exits", *common,
                             f"hydra.run.dir={tmp_path / 'run'}"], cwd=tmp_path, env=env, capture_output=True,
                            text=True, timeout=600)
    assert single.returncode == 2, single.stderr[-3000:]
    line = [ln for ln in single.stderr.splitlines() if ln.startswith("[acopfbench] run ")]
    assert len(line) == 1 and "method 'exits' (plugin acopfbench-broken 0.3.0) failed in fit: it called " \
                               "sys.exit(0)" in line[0], single.stderr[-3000:]
    sweep = tmp_path / "sweep"
    out = subprocess.run([sys.executable, "-m", "acopfbench", "-m", "method=exits,hangs,flat", "method.timeout_s=3",
                          *common, f"hydra.sweep.dir={sweep}"], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 1, out.stderr[-3000:]
    assert out.stderr.strip().splitlines()[-1] == (f"acopfbench: 2 of 3 jobs of the sweep did not finish (2 FAILED, "
                                                   f"0 KILLED; {sweep / 'summary.csv'})"), out.stderr[-3000:]
    summary = pd.read_csv(sweep / "summary.csv")
    assert list(zip(summary.method, summary.status)) == [("exits", "FAILED"), ("hangs", "FAILED"), ("flat", "FINISHED")]
    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name("acopfbench")
    runs = client.search_runs([exp.experiment_id])
    parent = next(r for r in runs if r.data.tags.get("acopfbench.kind") == "sweep")
    jobs = {r.data.tags["method"]: r for r in runs if r.data.tags.get("mlflow.parentRunId") == parent.info.run_id}
    assert {m: r.info.status for m, r in jobs.items()} == dict(zip(summary.method, summary.status))
    assert "it called sys.exit(0)" in jobs["exits"].data.tags["error"]
    assert ("method 'hangs' (plugin acopfbench-broken 0.3.0) exceeded method.timeout_s=3 s in fit"
            in jobs["hangs"].data.tags["error"])
    assert parent.info.status == "FAILED"
