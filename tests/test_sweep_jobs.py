"""Tests of acopfbench/tracking/sweep_jobs.py and the summary and ending of a sweep
(acopfbench/tracking/sweep_parent.py) built on it: the jobs of the sweep's plan that never started
are listed NOT_STARTED, a job's status in ``summary.csv`` is the one its MLflow run ended with
(reconciled when the sweep ends), and a sweep stopped by SIGTERM as it starts ends its parent run
KILLED, with a summary.  In-process, without Hydra's launcher: job directories are made as a
sweep leaves them, MLflow runs in a temporary store (issue 26)."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml
from mlflow.tracking import MlflowClient
from omegaconf import OmegaConf

from acopfbench.tracking.sweep_jobs import NOT_STARTED, read_status, write_plan, write_status
from acopfbench.tracking.sweep_parent import SweepCallback, close_open_sweep, last_sweep, sweep_summary
from acopfbench.tracking.tracker import SUMMARY_FILE, Tracker

from tests.conftest import mlflow_store

BASE = {"case": "22", "method": {"name": "flat"}, "local_frac": 0.0, "seed": 0}
JOBS = [["method=flat", "seed=0"], ["method=random", "seed=0"], ["method=flat", "seed=1"], ["method=random", "seed=1"]]


def _job_dir(sweep: Path, i: int, overrides: list[str]) -> Path:
    """A job directory as Hydra's launcher leaves it: its saved config and overrides."""
    d = sweep / str(i)
    (d / ".hydra").mkdir(parents=True)
    values = dict(o.split("=", 1) for o in overrides)
    cfg = {**BASE, "method": {"name": values["method"]}, "seed": int(values["seed"])}
    (d / ".hydra" / "config.yaml").write_text(yaml.safe_dump(cfg))
    (d / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(overrides))
    return d


def test_the_jobs_a_sweep_never_started_are_listed_not_started(tmp_path):
    sweep = tmp_path / "sweep"
    token = write_plan(sweep, JOBS, OmegaConf.create(BASE))
    d0 = _job_dir(sweep, 0, JOBS[0])
    write_status(d0, "FINISHED", sweep=token, metrics={"cost_ratio_mean": 1.25, "global_rate": 1.0, "other": 3})
    d1 = _job_dir(sweep, 1, JOBS[1])
    (d1 / "metrics.json").write_text('{"cost_ratio_mean": 9.0}')  # written, then the run was killed
    write_status(d1, "KILLED", sweep=token)
    d2 = _job_dir(sweep, 2, JOBS[2])  # an earlier sweep's job in the same folder: not this sweep's
    (d2 / "metrics.json").write_text('{"cost_ratio_mean": 1.0}')
    write_status(d2, "FINISHED", sweep="an-earlier-sweep", metrics={"cost_ratio_mean": 1.0})
    table = sweep_summary(sweep)
    assert list(table.job) == ["0", "1", "2", "3"]
    assert list(table.status) == ["FINISHED", "KILLED", NOT_STARTED, NOT_STARTED]
    assert list(table.method) == ["flat", "random", "flat", "random"] and list(table.seed) == [0, 0, 1, 1]
    assert table.cost_ratio_mean[0] == 1.25 and pd.isna(table.cost_ratio_mean[1])  # not the stale metrics.json
    assert list(table.run_dir) == [str(d0), str(d1), "", ""]
    # a job that started and left a RUNNING record: RUNNING while the sweep runs, FAILED once it ended
    d3 = _job_dir(sweep, 3, JOBS[3])
    write_status(d3, "RUNNING", sweep=token)
    assert sweep_summary(sweep).status[3] == "RUNNING"
    SweepCallback().on_multirun_end(OmegaConf.create({"hydra": {"sweep": {"dir": str(sweep)}},
                                                      "tracking": {"enabled": False}}))
    written = pd.read_csv(sweep / SUMMARY_FILE)
    assert list(written.status) == ["FINISHED", "KILLED", NOT_STARTED, "FAILED"]
    outcome = last_sweep()
    assert (outcome.jobs, outcome.failed, outcome.killed, outcome.not_started, outcome.unfinished) == (4, 1, 1, 1, 3)
    assert "(1 FAILED, 1 KILLED, 1 NOT_STARTED;" in outcome.describe()


def _parent_with_children(uri: str, sweep: Path, token: str):
    """A sweep's parent run and three child runs: (tracker of the parent, {job: run id})."""
    parent = Tracker(True, uri, "acopfbench")
    parent.start("sweep", tags={"acopfbench.kind": "sweep"})
    ids = {}
    for i in range(3):
        d = _job_dir(sweep, i, JOBS[i])
        t = Tracker(True, uri, "acopfbench")
        ids[i] = t.start(f"job{i}", tags={"run_dir": str(d), "acopfbench.kind": "job"}, parent_id=parent.run_id)
        write_status(d, "RUNNING", run_id=ids[i], sweep=token)
    return parent, ids


def test_summary_and_mlflow_agree_when_a_sweep_ends(tmp_path, tmp_path_factory):
    """Job 0 wrote FAILED in its directory and stopped before MLflow heard it; job 1 stopped with
    its run open and no word; job 2's run ended FINISHED with its directory's record left RUNNING;
    job 3 never started.  Ended by a signal, every record agrees with MLflow."""
    from acopfbench.tracking import sweep_parent
    uri = mlflow_store(tmp_path_factory, tmp_path / "mlflow.db")
    sweep = tmp_path / "sweep"
    token = write_plan(sweep, JOBS, OmegaConf.create(BASE))
    parent, ids = _parent_with_children(uri, sweep, token)
    write_status(sweep / "0", "FAILED", reason="RuntimeError: x", run_id=ids[0], sweep=token)
    client = MlflowClient(tracking_uri=uri)
    client.set_terminated(ids[2], status="FINISHED")
    sweep_parent._open_sweep(parent, sweep)
    close_open_sweep("KILLED")
    statuses = {i: client.get_run(ids[i]).info.status for i in ids}
    assert statuses == {0: "FAILED", 1: "KILLED", 2: "FINISHED"}
    table = pd.read_csv(sweep / SUMMARY_FILE)
    assert list(table.status) == ["FAILED", "KILLED", "FINISHED", NOT_STARTED]
    for i, status in statuses.items():
        assert read_status(sweep / str(i))["status"] == status
    p = client.get_run(parent.run_id)
    assert p.info.status == "KILLED" and p.data.metrics["jobs_not_started"] == 1
    assert SUMMARY_FILE in {a.path for a in client.list_artifacts(parent.run_id)}


@pytest.mark.parametrize("when", ["opening the store", "creating the parent run"])
def test_sigterm_as_a_sweep_starts_ends_its_parent_killed_with_a_summary(tmp_path, tmp_path_factory, monkeypatch,
                                                                          fresh_signals, when):
    """A real SIGTERM while the sweep's callback opens MLflow or creates the parent run (the sweep
    then ends as run_entry ends it: close_open_sweep): no parent run is left RUNNING, and
    summary.csv lists both jobs, NOT_STARTED."""
    from acopfbench.core.progress import Interrupted
    from acopfbench.tracking import sweep_parent
    uri = mlflow_store(tmp_path_factory, tmp_path / "mlflow.db")
    sweep = tmp_path / "sweep"

    def sigterm():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.5)
    if when == "opening the store":
        real_init = Tracker.__init__

        def init(self, *a, **k):
            sigterm()
            real_init(self, *a, **k)
        monkeypatch.setattr(sweep_parent.Tracker, "__init__", init)
    else:
        real_start = Tracker.start

        def start(self, *a, **k):
            sigterm()
            return real_start(self, *a, **k)
        monkeypatch.setattr(sweep_parent.Tracker, "start", start)
    config = OmegaConf.create({**BASE, "tracking": {"enabled": True, "uri": uri, "experiment": "acopfbench"},
                               "hydra": {"sweep": {"dir": str(sweep)}, "overrides": {"task": ["method=flat,random"]},
                                         "sweeper": {"_target_": "hydra._internal.core_plugins.basic_sweeper."
                                                                 "BasicSweeper", "params": None},
                                         "launcher": {"_target_": "BasicLauncher"}}})
    with pytest.raises(Interrupted):
        SweepCallback().on_multirun_start(config)
    monkeypatch.undo()  # the real Tracker again
    close_open_sweep("KILLED")  # what run_entry does on the Interrupted
    table = pd.read_csv(sweep / SUMMARY_FILE)
    assert list(zip(table.method, table.status)) == [("flat", NOT_STARTED), ("random", NOT_STARTED)]
    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name("acopfbench")
    runs = client.search_runs([exp.experiment_id]) if exp is not None else []
    if when == "opening the store":
        assert runs == []
    else:
        assert [r.info.status for r in runs] == ["KILLED"]
        assert SUMMARY_FILE in {a.path for a in client.list_artifacts(runs[0].info.run_id)}


def test_the_summary_names_the_network_a_job_ran(tmp_path):
    """A job that took its network from an exported folder (``data.source``) writes its own
    ``config.yaml`` after adopting it; the summary reads that, not Hydra's, written before."""
    from acopfbench.tracking.sweep_jobs import write_status
    from acopfbench.tracking.sweep_parent import sweep_summary
    job = tmp_path / "0"
    (job / ".hydra").mkdir(parents=True)
    (job / ".hydra" / "config.yaml").write_text("case: '22'\nmethod: {name: flat}\nlocal_frac: 0.0\nseed: 0\n")
    (job / "config.yaml").write_text("case: WB5\nmethod: {name: flat}\nlocal_frac: 0.0\nseed: 0\n")
    write_status(job, "FINISHED", metrics={"cost_ratio_mean": 1.0})
    rows = sweep_summary(tmp_path)
    assert list(rows["case"]) == ["WB5"] and list(rows["status"]) == ["FINISHED"]
