"""The launchers that take a sweep past one process, exercised: Hydra's joblib launcher (jobs in
worker processes) and the submitit launcher in its local mode (``hydra/launcher=submitit_local``:
jobs submitted as separate processes through submitit, the code path of ``submitit_slurm`` but for
the scheduler).  Each runs a 2-job sweep whose runs are tracked under one MLflow parent run, with
the dataset read from a shared cache built beforehand (its files are not rewritten).

Slow (``make test-slow``): three CLI processes, two of them sweeps through a launcher (about 75
CPU-seconds together)."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from acopfbench.tracking import tracker as tracking

from tests.test_tracking import all_runs, cli, sqlite_uri

pytest.importorskip("hydra_plugins.hydra_joblib_launcher", reason="pip install hydra-joblib-launcher")
pytest.importorskip("hydra_plugins.hydra_submitit_launcher", reason="pip install hydra-submitit-launcher")

pytestmark = pytest.mark.slow

DATA = ["case=22", "data.n_samples=40", "data.certificate=false"]  # the settings of the shared cache's dataset


@pytest.fixture(scope="module")
def built_cache(tmp_path_factory):
    """The shared cache with the dataset of ``DATA`` in it, and the modification times of its files
    (a cache of this module's own: the session's cache, tests/conftest.py, may grow meanwhile)."""
    cache = tmp_path_factory.mktemp("launcher-cache")
    out = cli(["-m", "acopfbench.build_data", *DATA, f"data.cache_dir={cache}",
               f"hydra.run.dir={tmp_path_factory.mktemp('build')}"], cwd=cache)
    assert out.returncode == 0, out.stderr[-3000:]
    summary = out.stdout[out.stdout.rindex("\n{\n") + 1:]  # the JSON summary after the log lines
    root = Path(json.loads(summary)["path"])
    files = {p: p.stat().st_mtime_ns for p in root.rglob("*") if p.is_file()}
    assert any(p.suffix == ".parquet" for p in files)
    return cache, files


@pytest.mark.parametrize("launcher, extra", [
    ("joblib", ["hydra.launcher.n_jobs=2"]),
    ("submitit_local", ["hydra.launcher.timeout_min=20", "hydra.launcher.cpus_per_task=1"]),
])
def test_two_job_sweep_through_a_launcher(built_cache, tmp_path, launcher, extra):
    cache, files = built_cache
    sweep = tmp_path / "sweep"
    uri = sqlite_uri(tmp_path / "mlflow.db")
    out = cli(["-m", "acopfbench", "-m", "method=flat", "seed=0,1", *DATA, f"hydra/launcher={launcher}", *extra,
               f"hydra.sweep.dir={sweep}", f"data.cache_dir={cache}", f"tracking.uri={uri}"], cwd=tmp_path,
              timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    _, runs = all_runs(uri)
    parents = [r for r in runs if r.data.tags.get("acopfbench.kind") == "sweep"]
    assert len(parents) == 1
    parent = parents[0]
    assert parent.info.status == "FINISHED"
    assert parent.data.tags["launcher"] == {"joblib": "JoblibLauncher", "submitit_local": "LocalLauncher"}[launcher]
    children = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == parent.info.run_id]
    assert len(children) == 2 == len(runs) - 1
    assert sorted(int(r.data.params["seed"]) for r in children) == [0, 1]
    for r in children:
        assert r.info.status == "FINISHED"
        assert r.data.metrics["convergence_rate"] == 1.0 and r.data.metrics["n_test"] == 4
        assert Path(r.data.tags["run_dir"]).parent == sweep
    assert parent.data.metrics["jobs"] == 2 and parent.data.metrics["jobs_failed"] == 0
    if launcher == "submitit_local":
        assert (sweep / ".submitit").is_dir()  # the jobs went through submitit
    # the summary table of the multirun, printed and written as CSV
    summary = pd.read_csv(sweep / tracking.SUMMARY_FILE)
    assert list(summary.status) == ["FINISHED", "FINISHED"] and list(summary.seed) == [0, 1]
    assert "2 of 2 jobs finished" in out.stdout
    # the dataset was read from the shared cache, not rebuilt
    assert {p: p.stat().st_mtime_ns for p in files} == files


def test_the_slurm_preset_composes_with_its_settings():
    """``hydra/launcher=slurm`` (conf/hydra/launcher/slurm.yaml): submitit's Slurm launcher with one
    CPU per job and OMP_NUM_THREADS=1 in the job's setup; a partition given on the command line
    reaches it.  Composition only (no scheduler here)."""
    from hydra import compose, initialize_config_dir

    from acopfbench.app.schema import register
    register()
    conf = Path(__file__).resolve().parents[1] / "conf"
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        cfg = compose("config", overrides=["hydra/launcher=slurm", "hydra.launcher.partition=cpu"],
                      return_hydra_config=True)
    la = cfg.hydra.launcher
    assert la._target_.endswith("SlurmLauncher") and la.partition == "cpu"
    assert la.cpus_per_task == 1 and "export OMP_NUM_THREADS=1" in list(la.setup)
