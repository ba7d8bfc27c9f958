"""Tests of acopfbench/bench/tracked_job.py's resumable sweeps and provenance: the configuration
digest that identifies a job across reruns, ``tracking.skip_finished`` (a job that finished before
is not run again), and the params naming the method's package and version, with the job's
overrides as a tag.  No solver: the job's work is a stub."""

from __future__ import annotations

from pathlib import Path

from hydra import compose, initialize_config_dir
from mlflow.tracking import MlflowClient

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
                                    "parallel.n_jobs=1", "progress=false", "tracking.skip_finished=true"))
    assert base != config_hash(_cfg("method=flat", "seed=2"))
    assert base != config_hash(_cfg("method=flat", "seed=1", "data.n_samples=100"))


def _outcome(calls):
    def work():
        calls.append(1)
        return RunOutcome({"cost_ratio_mean": 1.5}, {"dataset_key": "k", "network_fingerprint": "f",
                                                     "package_version": "0", "n_samples": 1, "variation": 0.0,
                                                     "case": "case22loop", "ipopt_options": {}})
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
