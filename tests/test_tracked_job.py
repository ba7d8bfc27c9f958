"""Tests of acopfbench/bench/tracked_job.py's resumable sweeps and provenance: the configuration
digest that identifies a job across reruns, ``tracking.skip_finished`` (a job that finished before
is not run again), and the params naming the method's package and version, with the job's
overrides as a tag; how a job ends whatever stops it (a signal while MLflow is opened or while a
finished run is logged, a SystemExit, a reused run directory), its status the same in MLflow and in
its run directory.  No solver: the job's work is a stub."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from mlflow.tracking import MlflowClient
from omegaconf import OmegaConf

from acopfbench.app.schema import register
from acopfbench.bench.experiment import RunOutcome
from acopfbench.bench.tracked_job import config_hash, tracked_run

from tests.conftest import mlflow_store

register()

REPO = Path(__file__).resolve().parents[1]


def _cfg(*overrides):
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return compose("config", overrides=list(overrides))


def test_the_digest_ignores_where_a_run_logs_and_caches():
    base = config_hash(_cfg("method=flat", "seed=1"))
    assert base == config_hash(_cfg("method=flat", "seed=1", "tracking.uri=sqlite:///x.db", "data.cache_dir=/c",
                                    "parallel.n_jobs=1", "progress=false", "tracking.skip_finished=true",
                                    "method.timeout_s=60"))
    assert base != config_hash(_cfg("method=flat", "seed=2"))
    assert base != config_hash(_cfg("method=flat", "seed=1", "data.n_samples=100"))


def _outcome(calls):
    def work():
        calls.append(1)
        return RunOutcome({"cost_ratio_mean": 1.5}, {"dataset_key": "k", "network_fingerprint": "f",
                                                     "package_version": "0", "n_samples": 1, "variation": 0.0,
                                                     "case": "case22loop", "ipopt_options": {},
                                                     "sampler": {"kind": "uniform", "variation": 0.0},
                                                     "samples_infeasible": 0, "samples_multiple_optima": 0})
    return work


def test_skip_finished_runs_a_job_once(tmp_path, tmp_path_factory, capsys):
    uri = mlflow_store(tmp_path_factory, tmp_path / "mlflow.db")
    over = ["method=flat", f"tracking.uri={uri}", "tracking.skip_finished=true"]
    cfg = _cfg(*over)
    calls: list = []
    for d in "abc":
        (tmp_path / d).mkdir()
    m1 = tracked_run(cfg, tmp_path / "a", True, _outcome(calls), overrides=over)
    m2 = tracked_run(cfg, tmp_path / "b", True, _outcome(calls), overrides=over)
    assert calls == [1] and m1 == m2 == {"cost_ratio_mean": 1.5}
    assert "skipped, finished before as run" in capsys.readouterr().out
    client = MlflowClient(tracking_uri=uri)
    runs = client.search_runs([client.get_experiment_by_name("acopfbench").experiment_id])
    assert len(runs) == 1 and runs[0].info.status == "FINISHED"
    r = runs[0]
    assert r.data.params["method_package"] == "acopfbench" and r.data.params["method_package_version"] == "0.1.0"
    assert r.data.tags["acopfbench.overrides"] == " ".join(over)
    assert r.data.tags["acopfbench.config_hash"] == config_hash(cfg)
    # without the flag the job runs again
    tracked_run(_cfg("method=flat", f"tracking.uri={uri}"), tmp_path / "c", True, _outcome(calls))
    assert calls == [1, 1]
    # a FAILED run of another configuration is no reason to skip it
    cfg2 = _cfg("method=flat", "seed=7", f"tracking.uri={uri}", "tracking.skip_finished=true")

    def boom():
        raise RuntimeError("x")
    for d in "de":
        (tmp_path / d).mkdir()
    assert tracked_run(cfg2, tmp_path / "d", True, boom) is None
    tracked_run(cfg2, tmp_path / "e", True, _outcome(calls))
    assert calls == [1, 1, 1]


# ------------------------------------------------------------------------------------------------
# how a job ends, whatever stops it (issue 26): config.yaml and interrupted.txt after a signal
# during MLflow's set-up, no stale results in a reused run directory, one status in MLflow and in
# the run directory
# ------------------------------------------------------------------------------------------------

def _sigterm_self():
    """A real SIGTERM to this process; acopfbench's handler raises it here (or holds it)."""
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(0.5)


def test_a_signal_while_mlflow_is_opened_leaves_config_and_interrupted_txt(tmp_path, tmp_path_factory, monkeypatch,
                                                                           fresh_signals):
    from acopfbench.bench import tracked_job
    from acopfbench.core.progress import Interrupted
    from acopfbench.tracking.sweep_jobs import read_status
    real = tracked_job.Tracker

    def opening(*a, **k):
        _sigterm_self()
        return real(*a, **k)
    monkeypatch.setattr(tracked_job, "Tracker", opening)
    calls: list = []
    cfg = _cfg("method=flat", f"tracking.uri={mlflow_store(tmp_path_factory, tmp_path / 'mlflow.db')}")
    with pytest.raises(Interrupted):
        tracked_run(cfg, tmp_path / "run", False, _outcome(calls))
    assert calls == []
    assert OmegaConf.load(tmp_path / "run" / "config.yaml").method.name == "flat"
    assert (tmp_path / "run" / "interrupted.txt").read_text().startswith("interrupted by SIGTERM at ")
    assert read_status(tmp_path / "run")["status"] == "KILLED"


def _writes_metrics(run_dir: Path, calls):
    work = _outcome(calls)

    def run():
        (run_dir / "metrics.json").write_text(json.dumps({"cost_ratio_mean": 1.5}))
        return work()
    return run


def test_a_failed_run_in_a_reused_run_directory_leaves_no_stale_metrics(tmp_path, tmp_path_factory):
    from acopfbench.tracking.sweep_jobs import read_status
    uri = mlflow_store(tmp_path_factory, tmp_path / "mlflow.db")
    d = tmp_path / "run"
    calls: list = []
    assert tracked_run(_cfg("method=flat", f"tracking.uri={uri}"), d, True, _writes_metrics(d, calls)) is not None
    assert (d / "metrics.json").exists() and read_status(d)["status"] == "FINISHED"
    assert read_status(d)["metrics"]["cost_ratio_mean"] == 1.5

    def boom():
        raise RuntimeError("x")
    assert tracked_run(_cfg("method=flat", "seed=3", f"tracking.uri={uri}"), d, True, boom) is None
    assert not (d / "metrics.json").exists()
    st = read_status(d)
    assert st["status"] == "FAILED" and st["reason"] == "RuntimeError: x" and st["metrics"] == {}
    client = MlflowClient(tracking_uri=uri)
    runs = client.search_runs([client.get_experiment_by_name("acopfbench").experiment_id])
    assert sorted(r.info.status for r in runs) == ["FAILED", "FINISHED"]
    assert next(r for r in runs if r.info.status == "FAILED").info.run_id == st["run_id"]


def test_a_signal_while_a_finished_run_is_logged_ends_it_killed_in_both_records(tmp_path, tmp_path_factory,
                                                                                monkeypatch, fresh_signals):
    """metrics.json is written, then SIGTERM while the artifacts are logged: MLflow and the run
    directory both say KILLED (the summary used to say FINISHED, from metrics.json)."""
    from acopfbench.core.progress import Interrupted
    from acopfbench.tracking.sweep_jobs import read_status
    from acopfbench.tracking.tracker import Tracker
    uri = mlflow_store(tmp_path_factory, tmp_path / "mlflow.db")
    real = Tracker.log_artifacts

    def logging_artifacts(self, path):
        if not (Path(path) / "interrupted.txt").exists():  # the finished run's, not the KILLED one's
            _sigterm_self()
        return real(self, path)
    monkeypatch.setattr(Tracker, "log_artifacts", logging_artifacts)
    d = tmp_path / "run"
    with pytest.raises(Interrupted):
        tracked_run(_cfg("method=flat", f"tracking.uri={uri}"), d, True, _writes_metrics(d, []))
    client = MlflowClient(tracking_uri=uri)
    (run,) = client.search_runs([client.get_experiment_by_name("acopfbench").experiment_id])
    assert run.info.status == "KILLED" and read_status(d)["status"] == "KILLED"
    assert read_status(d)["run_id"] == run.info.run_id


def test_sys_exit_outside_the_method_fails_the_job_and_never_ends_the_sweep(tmp_path):
    from acopfbench.tracking.sweep_jobs import read_status

    def exits():
        raise SystemExit(0)
    cfg = _cfg("method=flat", "tracking.enabled=false")
    assert tracked_run(cfg, tmp_path / "a", True, exits) is None  # a job of a sweep: the sweep goes on
    assert read_status(tmp_path / "a")["status"] == "FAILED"
    with pytest.raises(RuntimeError, match=r"SystemExit\(0\) raised outside the method's code"):
        tracked_run(cfg, tmp_path / "b", False, exits)  # a single run: an error, never exit status 0
    assert read_status(tmp_path / "b")["reason"] == "SystemExit: 0"
