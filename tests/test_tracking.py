"""Tests of acopfbench/tracking/tracker.py and the tracked CLI (acopfbench/app/main.py): a Tracker run in a
temporary sqlite store, concurrent writers, an unreachable store, and Hydra multiruns (one parent
run per sweep, one child per job, a failed job that does not stop the sweep)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pandas as pd
import pytest
from mlflow.tracking import MlflowClient
from omegaconf import OmegaConf

from acopfbench.tracking import provenance
from acopfbench.tracking import tracker as tracking
from acopfbench.tracking.tracker import PARENT_FILE, Tracker

from tests.conftest import mlflow_store, once_per_session, shared_cache  # noqa: F401  (shared_cache: test_launchers)

REPO = Path(__file__).resolve().parents[1]
UNREACHABLE = "http://127.0.0.1:9"  # the discard port: nothing listens there
FAST_FAIL_ENV = {"MLFLOW_HTTP_REQUEST_MAX_RETRIES": "0", "MLFLOW_HTTP_REQUEST_TIMEOUT": "2"}


def sqlite_uri(path: Path) -> str:
    return f"sqlite:///{path}"


def cli(args, cwd: Path, env: dict | None = None, timeout: float = 300):
    full_env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO), **(env or {})}
    return subprocess.run([sys.executable, *args], cwd=cwd, env=full_env, capture_output=True, text=True,
                          timeout=timeout)


def all_runs(uri: str, experiment: str = "acopfbench"):
    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name(experiment)
    assert exp is not None, f"no experiment {experiment!r} at {uri}"
    return client, client.search_runs([exp.experiment_id], max_results=1000)


# ------------------------------------------------------------------------------------------------
# one Tracker run
# ------------------------------------------------------------------------------------------------

def test_tracker_logs_params_metrics_artifacts_and_finishes(tmp_path, tmp_path_factory, monkeypatch):
    monkeypatch.chdir(tmp_path)
    uri = mlflow_store(tmp_path_factory, tmp_path / "store" / "mlflow.db")
    tr = Tracker(True, uri, "unit")
    assert tr.enabled
    rid = tr.start("r1", tags={"case": "22", "acopfbench.kind": "job"})
    assert rid
    tr.log_params({"case": "22", "hidden": json.dumps([256, 256]), "local_frac": 0.5})
    tr.log_metrics({"cost_ratio_mean": 1.25, "n_test": 20, "flag": True, "nan": float("nan"),
                    "missing": None, "note": "text"})
    tr.log_curves(pd.DataFrame({"model": ["nn1"] * 3, "epoch": [0, 1, 2], "train_loss": [3.0, 2.0, 1.0],
                                "val_loss": [3.5, float("nan"), 1.5]}))
    art = tmp_path / "art"
    art.mkdir()
    (art / "metrics.json").write_text('{"cost_ratio_mean": 1.25}')
    (art / "sub").mkdir()
    (art / "sub" / "x.txt").write_text("x")
    tr.log_artifacts(art)
    tr.set_tag("extra", 7)
    tr.end("FINISHED")
    assert tr.enabled  # nothing failed on the way

    client = MlflowClient(tracking_uri=uri)
    run = client.get_run(rid)
    assert run.info.status == "FINISHED" and run.info.run_name == "r1"
    assert run.data.params == {"case": "22", "hidden": "[256, 256]", "local_frac": "0.5"}
    m = run.data.metrics
    assert m["cost_ratio_mean"] == 1.25 and m["n_test"] == 20 and m["flag"] == 1.0
    assert m["nan"] != m["nan"]  # a NaN metric (a failed run's cost ratio) is logged as NaN
    assert "note" not in m  # strings are not metrics
    assert run.data.tags["case"] == "22" and run.data.tags["extra"] == "7"
    hist = client.get_metric_history(rid, "curve.nn1.train_loss")
    assert sorted((h.step, h.value) for h in hist) == [(0, 3.0), (1, 2.0), (2, 1.0)]
    assert sorted(h.step for h in client.get_metric_history(rid, "curve.nn1.val_loss")) == [0, 2]
    names = {a.path for a in client.list_artifacts(rid)}
    assert names == {"metrics.json", "sub"}
    assert [a.path for a in client.list_artifacts(rid, "sub")] == ["sub/x.txt"]
    # the artifacts live beside the store, not under the working directory
    assert run.info.artifact_uri.startswith((tmp_path / "store" / "mlartifacts").as_uri())
    assert not (tmp_path / "mlruns").exists() and not (tmp_path / "runs").exists()


def test_disabled_tracker_is_a_no_op(tmp_path):
    tr = Tracker(False, sqlite_uri(tmp_path / "m.db"), "unit")
    assert tr.start("r") is None
    tr.log_params({"a": 1})
    tr.log_metrics({"b": 2.0})
    tr.end()
    assert not (tmp_path / "m.db").exists()


def test_flatten():
    assert tracking.flatten({"a": {"b": 1, "c": [1, 2]}, "d": None}) == {"a.b": 1, "a.c": "[1, 2]", "d": None}


# ------------------------------------------------------------------------------------------------
# concurrent writers
# ------------------------------------------------------------------------------------------------

WRITER = textwrap.dedent("""
    import sys, time
    import mlflow  # imported before the barrier, so that both writers start together
    from acopfbench.tracking.tracker import Tracker
    uri, tag, go = sys.argv[1], sys.argv[2], float(sys.argv[3])
    time.sleep(max(0.0, go - time.time()))
    lost = 0
    for i in range(10):
        t = Tracker(True, uri, "concurrent")
        t.start(run_name=f"{tag}-{i}", tags={"writer": tag})
        t.log_params({"i": i, "writer": tag})
        t.log_metrics({"i": float(i)})
        t.end("FINISHED")
        lost += not t.enabled
    print(f"writer {tag} lost {lost}")
""")


def _two_writers(tmp_path: Path, uri: str) -> list[str]:
    go = time.time() + 6.0
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
    procs = [subprocess.Popen([sys.executable, "-c", WRITER, uri, tag, str(go)], cwd=tmp_path, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for tag in "AB"]
    outs = [p.communicate(timeout=240) for p in procs]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err[-3000:]
    return [o for o, _ in outs]


def _assert_twenty_runs(uri: str, outs):
    client, runs = all_runs(uri, "concurrent")
    names = sorted(r.info.run_name for r in runs)
    assert names == sorted(f"{w}-{i}" for w in "AB" for i in range(10)), outs
    assert all(r.info.status == "FINISHED" for r in runs)
    assert all(r.data.metrics["i"] == float(r.data.params["i"]) for r in runs)


@pytest.mark.slow  # two writer processes, each importing MLflow, after a 6 s barrier
def test_two_processes_into_one_existing_store_lose_no_run(tmp_path):
    uri = sqlite_uri(tmp_path / "mlflow.db")
    Tracker(True, uri, "concurrent")  # the store and the experiment exist before the writers start
    outs = _two_writers(tmp_path, uri)
    assert all(o.strip().endswith("lost 0") for o in outs), outs
    _assert_twenty_runs(uri, outs)


@pytest.mark.slow  # as above
def test_two_processes_into_one_fresh_store_lose_no_run(tmp_path):
    """Both writers find the sqlite file absent and create MLflow's tables at the same time (the
    first jobs of two sweeps, or of a parallel launcher, sharing a new store)."""
    uri = sqlite_uri(tmp_path / "mlflow.db")
    outs = _two_writers(tmp_path, uri)
    assert all(o.strip().endswith("lost 0") for o in outs), outs
    _assert_twenty_runs(uri, outs)


# ------------------------------------------------------------------------------------------------
# an unreachable store
# ------------------------------------------------------------------------------------------------

def test_unreachable_uri_turns_tracking_off_and_warns_once(monkeypatch, capsys):
    for k, v in FAST_FAIL_ENV.items():
        monkeypatch.setenv(k, v)
    monkeypatch.setattr(tracking, "_WARNED", False)
    t0 = time.perf_counter()
    trackers = [Tracker(True, UNREACHABLE, "unit") for _ in range(3)]
    for tr in trackers:
        assert not tr.enabled
        assert tr.start("r") is None
        tr.log_params({"a": 1})
        tr.log_metrics({"b": 1.0})
        tr.log_artifacts(".")
        tr.end("FINISHED")
    assert time.perf_counter() - t0 < 30
    err = capsys.readouterr().err
    assert err.count("is unreachable") == 1
    assert UNREACHABLE in err


class _MigrationRace(Exception):
    """What alembic raises in the process that loses a race to migrate a new store (its message)."""


def _racing_client(fails: int):
    """An MlflowClient whose first ``fails`` constructions fail as a lost migration race does."""
    calls = {"n": 0}

    def make(*args, **kw):
        calls["n"] += 1
        if calls["n"] <= fails:
            raise _MigrationRace("Online migration expected to match one row when updating 'f5a4f2784254' "
                                 "to '0584bdc529eb' in 'alembic_version'; 0 found")
        return MlflowClient(*args, **kw)
    return make, calls


def test_a_store_another_process_is_migrating_is_opened_again(tmp_path_factory, tmp_path, monkeypatch, capsys):
    """Two processes creating one new sqlite store at once (the mlflow ui opened beside a first
    run): alembic fails in one of them part way.  The tracker opens the store again on a new engine
    once the other has finished, and tracks the run, instead of turning tracking off."""
    import mlflow.tracking
    uri = mlflow_store(tmp_path_factory, tmp_path / "mlflow.db")
    make, calls = _racing_client(fails=2)
    monkeypatch.setattr(mlflow.tracking, "MlflowClient", make)
    monkeypatch.setattr(tracking, "MIGRATION_WAIT_S", 0.01)
    monkeypatch.setattr(tracking, "_WARNED", False)
    tr = Tracker(True, uri, "unit")
    assert tr.enabled and calls["n"] == 3
    assert tr.start("r") is not None
    tr.end("FINISHED")
    assert "unreachable" not in capsys.readouterr().err


def test_a_store_left_half_migrated_says_to_move_it_aside(tmp_path, monkeypatch, capsys):
    """When opening it again keeps failing, the one warning names the file and what to do."""
    import mlflow.tracking
    db = tmp_path / "mlflow.db"
    make, calls = _racing_client(fails=100)
    monkeypatch.setattr(mlflow.tracking, "MlflowClient", make)
    monkeypatch.setattr(tracking, "MIGRATION_WAIT_S", 0.01)
    monkeypatch.setattr(tracking, "_WARNED", False)
    tr = Tracker(True, sqlite_uri(db), "unit")
    assert not tr.enabled and calls["n"] == 6
    err = capsys.readouterr().err
    assert f"move {db} aside" in err and "half-migrated" in err


def test_another_store_error_is_not_retried(tmp_path, monkeypatch):
    import mlflow.tracking
    calls = {"n": 0}

    def make(*args, **kw):
        calls["n"] += 1
        raise PermissionError("attempt to write a readonly database")
    monkeypatch.setattr(mlflow.tracking, "MlflowClient", make)
    monkeypatch.setattr(tracking, "_WARNED", False)
    assert not Tracker(True, sqlite_uri(tmp_path / "mlflow.db"), "unit").enabled
    assert calls["n"] == 1


def test_unreachable_uri_does_not_stall_each_tracker(monkeypatch):
    """With MLflow's default HTTP retries (7, exponential back-off from 2 s) one connection attempt
    to a dead server takes about four minutes; once a Tracker has found the store unreachable, the
    next ones in the same process (every job of a sweep, the sweep's end callback) must not wait
    again.  Here 2 retries with back-off factor 3 (3 + 6 s of sleep) stand for the default."""
    for k, v in FAST_FAIL_ENV.items():
        monkeypatch.setenv(k, v)
    monkeypatch.setattr(tracking, "_WARNED", False)
    assert not Tracker(True, UNREACHABLE, "unit").enabled
    monkeypatch.setenv("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "2")
    monkeypatch.setenv("MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR", "3")
    t0 = time.perf_counter()
    assert not Tracker(True, UNREACHABLE, "unit").enabled
    assert time.perf_counter() - t0 < 4


# ------------------------------------------------------------------------------------------------
# a store path that is no MLflow store (issue 26)
# ------------------------------------------------------------------------------------------------

def _one_warning(err: str, uri: str) -> str:
    lines = [ln for ln in err.splitlines() if "is unreachable" in ln]
    assert len(lines) == 1 and uri in lines[0], err[-3000:]
    return lines[0]


def test_a_store_path_that_is_a_folder_turns_tracking_off_at_once(tmp_path, monkeypatch, capsys):
    """MLflow retried a folder for about 106 s before its error; the run says so in one line at
    once, and nothing is made in or beside the folder."""
    folder = tmp_path / "store"
    folder.mkdir()
    monkeypatch.setattr(tracking, "_WARNED", False)
    monkeypatch.setattr(tracking, "_UNREACHABLE", set())
    t0 = time.perf_counter()
    tr = Tracker(True, sqlite_uri(folder), "unit")
    assert time.perf_counter() - t0 < 2
    assert not tr.enabled and tr.start("r") is None
    line = _one_warning(capsys.readouterr().err, sqlite_uri(folder))
    assert f"the MLflow store {folder} is a folder, not a sqlite file" in line
    assert not any(folder.iterdir()) and [p.name for p in tmp_path.iterdir()] == ["store"]


def test_another_programs_sqlite_file_is_not_made_a_store(tmp_path, monkeypatch, capsys):
    """A sqlite database of something else: MLflow wrote its tables into it; it is refused, byte for
    byte unchanged."""
    import sqlite3
    db = tmp_path / "results.db"
    con = sqlite3.connect(db)
    con.execute("CREATE TABLE samples (x REAL)")
    con.execute("INSERT INTO samples VALUES (1.5)")
    con.commit()
    con.close()
    before = db.read_bytes()
    monkeypatch.setattr(tracking, "_WARNED", False)
    monkeypatch.setattr(tracking, "_UNREACHABLE", set())
    t0 = time.perf_counter()
    assert not Tracker(True, sqlite_uri(db), "unit").enabled
    assert time.perf_counter() - t0 < 2
    line = _one_warning(capsys.readouterr().err, sqlite_uri(db))
    assert "is another program's sqlite database (tables: samples), not an MLflow store" in line
    assert db.read_bytes() == before


def test_a_damaged_store_is_said_so_and_not_retried(tmp_path_factory, tmp_path, monkeypatch, capsys):
    """A store with damaged pages: one line saying so (it was retried for 15 s as a migration race,
    with advice to move a half-migrated store aside)."""
    uri = mlflow_store(tmp_path_factory, tmp_path / "mlflow.db")
    db = tmp_path / "mlflow.db"
    good = db.read_bytes()
    db.write_bytes(good[:4096] + bytes(range(256)) * 16 * 19 + good[4096 * 20:])
    before = db.read_bytes()
    monkeypatch.setattr(tracking, "_WARNED", False)
    monkeypatch.setattr(tracking, "_UNREACHABLE", set())
    t0 = time.perf_counter()
    assert not Tracker(True, uri, "unit").enabled
    assert time.perf_counter() - t0 < 5
    line = _one_warning(capsys.readouterr().err, uri)
    assert f"the MLflow store {db} is a damaged sqlite database" in line and "half-migrated" not in line
    assert db.read_bytes() == before


@pytest.mark.slow  # MLflow creates and migrates a new store's tables (3-6 s)
def test_a_0_byte_file_is_a_new_store_for_a_run(tmp_path, monkeypatch):
    """What sqlite reads as an empty database (and what a creation interrupted before its first
    table leaves): a run makes it its store (the report refuses it: tests/test_report.py)."""
    db = tmp_path / "mlflow.db"
    db.touch()
    monkeypatch.setattr(tracking, "_UNREACHABLE", set())
    tr = Tracker(True, sqlite_uri(db), "unit")
    assert tr.enabled and tr.start("r") is not None
    tr.end("FINISHED")
    _, runs = all_runs(sqlite_uri(db), "unit")
    assert [r.info.status for r in runs] == ["FINISHED"]


@pytest.mark.slow  # a 2-job CLI sweep (the in-process tests above keep the unreachable store fast)
def test_unreachable_uri_sweep_still_writes_metrics(tmp_path_factory, tmp_path):
    sweep = tmp_path / "sweep"
    out = cli(["-m", "acopfbench", "-m", "seed=0,1", "case=22", "data.n_samples=40", "data.certificate=false",
               "model.max_epochs=3", f"hydra.sweep.dir={sweep}", f"data.cache_dir={shared_cache(tmp_path_factory)}",
               f"tracking.uri={UNREACHABLE}"], cwd=tmp_path, env=FAST_FAIL_ENV)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stderr.count("is unreachable") == 1, out.stderr[-3000:]
    for job in ("0", "1"):
        m = json.loads((sweep / job / "metrics.json").read_text())
        assert m["n_test"] == 4 and m["convergence_rate"] == 1.0
        assert (sweep / job / "instances.parquet").exists()
    assert not (sweep / PARENT_FILE).exists()


# ------------------------------------------------------------------------------------------------
# multiruns
# ------------------------------------------------------------------------------------------------

FOUR_JOBS = ["method=lagrangian,baker2020", "case=22", "local_frac=0.0,1.0", "data.n_samples=200",
             "data.certificate=false", "model.max_epochs=40"]


@pytest.fixture(scope="module")
def four_job_sweep(tmp_path_factory):
    """The 4-job sweep (lagrangian, baker2020) x (local_frac 0, 1) on the 22-bus loop, run once per
    session (whichever xdist worker asks first; tests/test_report.py reuses it) through the CLI:
    (sweep dir, tracking uri, seconds)."""
    def make(root: Path) -> dict:
        t0 = time.perf_counter()
        out = cli(["-m", "acopfbench", "-m", *FOUR_JOBS, f"hydra.sweep.dir={root / 'sweep'}",
                   f"data.cache_dir={shared_cache(tmp_path_factory)}",
                   f"tracking.uri={mlflow_store(tmp_path_factory, root / 'mlflow.db')}"], cwd=root)
        seconds = time.perf_counter() - t0
        assert out.returncode == 0, out.stderr[-3000:]
        (root / "stdout.txt").write_text(out.stdout)
        (root / "stderr.txt").write_text(out.stderr)
        return {"root": str(root), "seconds": seconds}

    done = once_per_session(tmp_path_factory, "four-job-sweep", make)
    root = Path(done["root"])
    return root / "sweep", sqlite_uri(root / "mlflow.db"), done["seconds"]


@pytest.mark.slow  # reads the 4-job CLI sweep (35 s to build): in make test-slow, so that make test stays under 3 min
def test_four_job_sweep_one_parent_four_children(four_job_sweep):
    sweep, uri, _ = four_job_sweep
    client, runs = all_runs(uri)
    parents = [r for r in runs if r.data.tags.get("acopfbench.kind") == "sweep"]
    assert len(parents) == 1
    parent = parents[0]
    assert parent.info.status == "FINISHED"
    assert (sweep / PARENT_FILE).read_text().strip() == parent.info.run_id
    assert parent.data.metrics["jobs"] == 4 and parent.data.metrics["jobs_failed"] == 0
    assert "method=lagrangian,baker2020" in parent.data.params["overrides"]
    children = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == parent.info.run_id]
    assert len(children) == 4 == len(runs) - 1
    grid = set()
    for r in children:
        assert r.info.status == "FINISHED"
        p = r.data.params
        assert {"case", "method", "local_frac"} <= set(p)
        assert p["case"] == "22"
        grid.add((p["method"], float(p["local_frac"])))
        assert "cost_ratio_mean" in r.data.metrics
        assert r.data.tags["method"] == p["method"]
        run_dir = Path(r.data.tags["run_dir"])
        assert run_dir.parent == sweep
        on_disk = json.loads((run_dir / "metrics.json").read_text())
        assert r.data.metrics["cost_ratio_mean"] == pytest.approx(on_disk["cost_ratio_mean"])
        arts = {a.path for a in client.list_artifacts(r.info.run_id)}
        assert {"metrics.json", "instances.parquet", "config.yaml", "context.json"} <= arts
    assert grid == {(m, lf) for m in ("lagrangian", "baker2020") for lf in (0.0, 1.0)}


@pytest.mark.slow  # reads the 4-job CLI sweep (35 s to build): in make test-slow, so that make test stays under 3 min
def test_four_job_sweep_reproduces_the_22bus_claim(four_job_sweep):
    _, uri, _ = four_job_sweep
    _, runs = all_runs(uri)
    by = {(r.data.params["method"], float(r.data.params["local_frac"])): r.data.metrics
          for r in runs if "method" in r.data.params}
    assert by[("lagrangian", 1.0)]["cost_ratio_mean"] <= 1.001
    assert by[("lagrangian", 0.0)]["cost_ratio_mean"] <= 1.001
    assert by[("baker2020", 1.0)]["cost_ratio_mean"] >= 1.2


@pytest.mark.slow  # reads the 4-job CLI sweep (35 s to build): in make test-slow, so that make test stays under 3 min
def test_four_job_sweep_leaves_nothing_in_cwd(four_job_sweep):
    sweep, _, _ = four_job_sweep
    root = sweep.parent
    names = {p.name for p in root.iterdir()}
    assert {"mlflow.db", "mlartifacts", "sweep"} <= names
    # no default run, sweep, dataset or MLflow folders beside them (runs/, multirun/, mlruns/, outputs/)
    assert not names & {"runs", "multirun", "mlruns", "outputs", "reports"}
    assert sorted(p.name for p in sweep.iterdir() if p.is_dir()) == ["0", "1", "2", "3"]


@pytest.mark.slow  # reads the 4-job CLI sweep (35 s to build): in make test-slow, so that make test stays under 3 min
def test_four_job_sweep_duration(four_job_sweep):
    _, _, seconds = four_job_sweep
    assert seconds < 120, f"the 4-job sweep took {seconds:.0f} s"


@pytest.mark.slow  # an end-to-end run of 6-17 s: in make test-slow, so that make test stays under 3 min
def test_sweep_with_a_failing_job_goes_on_and_reports_it(tmp_path_factory, tmp_path):
    """The failed job does not stop the sweep; the sweep then exits 1, its parent run is FAILED and
    tagged with the count, and summary.csv says which job failed (issue 18)."""
    sweep = tmp_path / "sweep"
    uri = mlflow_store(tmp_path_factory, tmp_path / "mlflow.db")
    out = cli(["-m", "acopfbench", "-m", "case=22,nope", "data.n_samples=40", "data.certificate=false",
               "model.max_epochs=3", f"hydra.sweep.dir={sweep}", f"data.cache_dir={shared_cache(tmp_path_factory)}",
               f"tracking.uri={uri}"], cwd=tmp_path)
    assert out.returncode == 1, out.stderr[-3000:]
    assert "FAILED" in out.stderr and "unknown case 'nope'" in out.stderr
    assert out.stderr.strip().splitlines()[-1] == (
        f"acopfbench: 1 of 2 jobs of the sweep did not finish (1 FAILED, 0 KILLED; {sweep / tracking.SUMMARY_FILE})")
    summary = pd.read_csv(sweep / tracking.SUMMARY_FILE)
    assert dict(zip(summary.case, summary.status)) == {"22": "FINISHED", "nope": "FAILED"}
    _, runs = all_runs(uri)
    parent = next(r for r in runs if r.data.tags.get("acopfbench.kind") == "sweep")
    jobs = {r.data.params["case"]: r for r in runs if r.data.tags.get("mlflow.parentRunId") == parent.info.run_id}
    assert set(jobs) == {"22", "nope"}
    assert jobs["22"].info.status == "FINISHED"
    assert jobs["nope"].info.status == "FAILED"
    assert "UnknownCaseError" in jobs["nope"].data.tags["error"]
    assert parent.info.status == "FAILED" and parent.data.tags["acopfbench.jobs_failed"] == "1"
    assert parent.data.metrics["jobs"] == 2 and parent.data.metrics["jobs_failed"] == 1
    failed_dir = Path(jobs["nope"].data.tags["run_dir"])
    assert "UnknownCaseError" in (failed_dir / "error.txt").read_text()
    assert not (failed_dir / "metrics.json").exists()
    assert (Path(jobs["22"].data.tags["run_dir"]) / "metrics.json").exists()


def _fake_job(sweep: Path, job: str, marker: str | None, case: str = "22") -> None:
    """A job directory as a sweep leaves it: its saved config and the file that says how it ended."""
    d = sweep / job
    (d / ".hydra").mkdir(parents=True)
    (d / ".hydra" / "config.yaml").write_text(f"case: '{case}'\nmethod: {{name: flat}}\nlocal_frac: 0.0\nseed: 0\n")
    if marker == "metrics.json":
        (d / marker).write_text(json.dumps({"cost_ratio_mean": 1.0}))
    elif marker:
        (d / marker).write_text("x")


def test_an_ended_sweep_lists_no_job_as_running_and_reports_its_failures(tmp_path, capsys):
    """In-process, no MLflow: at the end of a sweep a job that left no result is FAILED (KILLED after a
    signal), never RUNNING, and the outcome the entry point exits on counts it."""
    from acopfbench.tracking.sweep_parent import SweepCallback, close_open_sweep, last_sweep, sweep_summary
    sweep = tmp_path / "sweep"
    for job, marker in (("0", "metrics.json"), ("1", "error.txt"), ("2", "interrupted.txt"), ("3", None)):
        _fake_job(sweep, job, marker)
    assert list(sweep_summary(sweep).status) == ["FINISHED", "FAILED", "KILLED", "RUNNING"]  # while it runs
    config = OmegaConf.create({"hydra": {"sweep": {"dir": str(sweep)}}, "tracking": {"enabled": False}})
    SweepCallback().on_multirun_end(config)
    assert list(pd.read_csv(sweep / tracking.SUMMARY_FILE).status) == ["FINISHED", "FAILED", "KILLED", "FAILED"]
    outcome = last_sweep()
    assert (outcome.jobs, outcome.failed, outcome.killed, outcome.unfinished) == (4, 2, 1, 3)
    assert "3 of 4 jobs of the sweep did not finish" in outcome.describe()
    close_open_sweep("KILLED")  # nothing open: a no-op


@pytest.mark.slow  # an end-to-end run of 6-17 s: in make test-slow, so that make test stays under 3 min
def test_single_run_failure_exits_nonzero(tmp_path_factory, tmp_path):
    uri = mlflow_store(tmp_path_factory, tmp_path / "mlflow.db")
    out = cli(["-m", "acopfbench", "case=nope", f"hydra.run.dir={tmp_path / 'run'}",
               f"data.cache_dir={shared_cache(tmp_path_factory)}", f"tracking.uri={uri}"], cwd=tmp_path)
    assert out.returncode != 0
    assert "unknown case 'nope'" in out.stderr
    _, runs = all_runs(uri)
    assert [r.info.status for r in runs] == ["FAILED"]
    assert (tmp_path / "run" / "error.txt").exists()


# ------------------------------------------------------------------------------------------------
# interrupted runs: SIGINT (Ctrl-C) and SIGTERM (a scheduler) end the MLflow run as KILLED
# ------------------------------------------------------------------------------------------------

def _wait_for_running(uri: str, proc, n: int = 1, timeout: float = 180.0):
    """Poll the store until ``n`` runs are RUNNING (the process is in its run); their ids.  What each
    poll saw (or the error it met) is kept, so that a run that ended first says what was observed."""
    t0 = time.perf_counter()
    seen: list[str] = []

    def history() -> str:
        return "; ".join(seen[-12:])

    while time.perf_counter() - t0 < timeout:
        if proc.poll() is not None:
            out, err = proc.communicate()
            raise AssertionError(f"the run ended (status {proc.returncode}) before {n} runs were RUNNING; "
                                 f"last polls: {history()}; stderr: {err[-2000:]}")
        try:
            client = MlflowClient(tracking_uri=uri)
            exp = client.get_experiment_by_name("acopfbench")
            runs = client.search_runs([exp.experiment_id]) if exp is not None else []
            running = [r for r in runs if r.info.status == "RUNNING"]
            state = ",".join(f"{r.info.run_name}={r.info.status}" for r in runs) or "no run"
            if not seen or not seen[-1].endswith(state):
                seen.append(f"{time.perf_counter() - t0:.1f}s {state}")
            if len(running) >= n:
                return [r.info.run_id for r in running]
        except Exception as exc:  # noqa: BLE001 - recorded, and the poll goes on
            seen.append(f"{time.perf_counter() - t0:.1f}s {type(exc).__name__}: {str(exc)[:200]}")
        time.sleep(0.5)
    proc.kill()
    raise AssertionError(f"fewer than {n} RUNNING runs in {uri} after {timeout} s; last polls: {history()}")


def _interrupt(tmp_path_factory, tmp_path: Path, args: list[str], sig: int, n_running: int = 1):
    # a store with its tables made (a copy): neither the run nor this poll migrates a new file
    uri = mlflow_store(tmp_path_factory, tmp_path / "mlflow.db")
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    # a fresh dataset cache: the run is still labelling (or training) when the signal comes
    proc = subprocess.Popen([sys.executable, "-m", "acopfbench", *args, "case=22", "data.n_samples=400",
                             f"data.cache_dir={tmp_path / 'datasets'}", f"tracking.uri={uri}"],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ids = _wait_for_running(uri, proc, n_running)
    time.sleep(1.0)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=120)
    client, runs = all_runs(uri)
    return proc.returncode, out, err, client, {r.info.run_id: r for r in runs}, ids


@pytest.mark.slow  # a CLI run labelling a fresh 400-sample dataset until it is interrupted
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_ends_a_single_run_as_killed(tmp_path_factory, tmp_path, sig):
    rc, out, err, client, runs, ids = _interrupt(tmp_path_factory, tmp_path, [f"hydra.run.dir={tmp_path / 'run'}"], sig)
    assert rc == 128 + sig, err[-3000:]
    assert len(runs) == 1
    run = runs[ids[0]]
    assert run.info.status == "KILLED", err[-3000:]
    assert run.info.end_time is not None and run.info.end_time >= run.info.start_time
    assert run.data.tags["acopfbench.interrupted"] == signal.Signals(sig).name
    # what was finished is kept in the run directory and logged as artifacts
    note = (tmp_path / "run" / "interrupted.txt").read_text()
    assert note.startswith(f"interrupted by {signal.Signals(sig).name}")
    assert (tmp_path / "run" / "config.yaml").exists()
    arts = {a.path for a in client.list_artifacts(run.info.run_id)}
    assert {"interrupted.txt", "config.yaml"} <= arts
    assert f"interrupted by {signal.Signals(sig).name}" in err
    assert "Traceback" not in err


@pytest.mark.slow  # as above, through a CLI sweep
def test_sigterm_ends_a_sweep_and_its_parent_as_killed(tmp_path_factory, tmp_path):
    sweep = tmp_path / "sweep"
    rc, out, err, client, runs, ids = _interrupt(tmp_path_factory, tmp_path, ["-m", "seed=0,1", f"hydra.sweep.dir={sweep}"],
                                                 signal.SIGTERM, n_running=2)
    assert rc == 128 + signal.SIGTERM, err[-3000:]
    parent = next(r for r in runs.values() if r.data.tags.get("acopfbench.kind") == "sweep")
    assert parent.info.status == "KILLED", err[-3000:]
    children = [r for r in runs.values() if r.data.tags.get("mlflow.parentRunId") == parent.info.run_id]
    assert [r.info.status for r in children] == ["KILLED"]  # the second job never started
    # the summary of the sweep says what happened to each job, the one that never started too
    summary = pd.read_csv(sweep / tracking.SUMMARY_FILE)
    assert list(summary.status) == ["KILLED", "NOT_STARTED"]
    assert tracking.SUMMARY_FILE in {a.path for a in client.list_artifacts(parent.info.run_id)}


# ------------------------------------------------------------------------------------------------
# a user-input error ends a single run with status 2 and one line
# ------------------------------------------------------------------------------------------------

@pytest.mark.slow  # a CLI run of 7-12 s: make test-slow, so that make test stays under 3 min
def test_input_error_in_a_single_run_exits_2_with_one_line(tmp_path_factory, tmp_path):
    uri = mlflow_store(tmp_path_factory, tmp_path / "mlflow.db")
    out = cli(["-m", "acopfbench", "case=nope.m", f"hydra.run.dir={tmp_path / 'run'}",
               f"data.cache_dir={shared_cache(tmp_path_factory)}", f"tracking.uri={uri}"], cwd=tmp_path)
    assert out.returncode == 2, out.stderr[-3000:]
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert "nope.m" in lines[0] and "does not exist" in lines[0] and "FAILED" in lines[0]
    assert "Traceback" not in out.stderr
    _, runs = all_runs(uri)
    assert [r.info.status for r in runs] == ["FAILED"]
    assert runs[0].info.run_name == "nope-lagrangian-lf0.00-s0"  # a path case is named by its file
    assert "UnknownCaseError" in (tmp_path / "run" / "error.txt").read_text()


# ------------------------------------------------------------------------------------------------
# run records that follow MLflow's conventions
# ------------------------------------------------------------------------------------------------

@pytest.mark.slow  # reads the 4-job CLI sweep (35 s to build): in make test-slow, so that make test stays under 3 min
def test_sweep_runs_carry_mlflows_standard_tags_and_the_environment(four_job_sweep):
    _, uri, _ = four_job_sweep
    client, runs = all_runs(uri)
    exp = client.get_experiment_by_name("acopfbench")
    assert exp.tags["mlflow.experimentKind"] == "custom_model_development"  # the classic training view
    commit = provenance.git_commit()
    for r in runs:
        t, p = r.data.tags, r.data.params
        assert t["mlflow.user"] and t["mlflow.source.name"] == "acopfbench" and t["mlflow.source.type"] == "LOCAL"
        if commit != "unknown":  # a source checkout (not an installed wheel)
            assert t["mlflow.source.git.commit"] == commit
            assert t["acopfbench.git_dirty"] in ("true", "false")
        for key in ("env.python", "env.numpy", "env.torch", "env.casadi", "env.ipopt", "env.linear_solver",
                    "env.cpu", "env.cpu_count", "env.OMP_NUM_THREADS"):
            assert p.get(key), (key, r.info.run_name)
        assert int(p["env.cpu_count"]) == os.cpu_count()
        assert p["env.linear_solver"].startswith("MUMPS")
        assert p["env.ipopt"].count(".") == 2  # e.g. 3.14.19


@pytest.mark.slow  # reads the 4-job CLI sweep (35 s to build): in make test-slow, so that make test stays under 3 min
def test_training_curves_and_stage_times_are_logged_as_produced(four_job_sweep):
    sweep, uri, _ = four_job_sweep
    client, runs = all_runs(uri)
    run = next(r for r in runs if r.data.params.get("method") == "lagrangian")
    curves = pd.read_csv(Path(run.data.tags["run_dir"]) / "curves.csv")
    for model in ("nn1", "nn2"):
        hist = sorted(client.get_metric_history(run.info.run_id, f"curve.{model}.train_loss"), key=lambda m: m.step)
        on_disk = curves[curves.model == model].sort_values("epoch")
        assert [m.step for m in hist] == list(on_disk.epoch)  # one point per epoch, exactly once
        assert [m.value for m in hist] == pytest.approx(list(on_disk.train_loss), rel=1e-12)
        # sent during training (each epoch its own timestamp), not all at the end of the run
        assert hist[-1].timestamp - hist[0].timestamp > 0
        assert hist[-1].timestamp < run.info.end_time - 100
    for stage in ("dataset", "discovery", "train", "evaluate"):
        key = f"time.{stage}_s"
        if stage == "discovery" and key not in run.data.metrics:
            continue  # the dataset came from the cache: no discovery in this run
        assert run.data.metrics[key] >= 0.0, key


@pytest.mark.slow  # reads the 4-job CLI sweep (35 s to build): in make test-slow, so that make test stays under 3 min
def test_sweep_summary_table_is_printed_and_written(four_job_sweep):
    sweep, _, _ = four_job_sweep
    summary = pd.read_csv(sweep / tracking.SUMMARY_FILE)
    assert list(summary.columns[:9]) == ["job", "case", "method", "local_frac", "seed", "cost_ratio_mean",
                                         "global_rate", "ipopt_time_median_s", "status"]
    assert list(summary.job) == [0, 1, 2, 3] and set(summary.status) == {"FINISHED"}
    on_disk = {j: json.loads((sweep / str(j) / "metrics.json").read_text()) for j in summary.job}
    for r in summary.itertuples():
        assert r.cost_ratio_mean == pytest.approx(on_disk[r.job]["cost_ratio_mean"], rel=1e-12)
    stdout = (sweep.parent / "stdout.txt").read_text()
    assert "4 of 4 jobs finished" in stdout and "cost_ratio_mean" in stdout


@pytest.mark.slow  # reads the 4-job CLI sweep (35 s to build): in make test-slow, so that make test stays under 3 min
def test_job_log_tells_the_runs_story(four_job_sweep):
    sweep, _, _ = four_job_sweep
    text = (sweep / "0" / "acopfbench.log").read_text()
    for words in ("network case22loop", "dataset case22loop", "train nn1", "epochs", "evaluate lagrangian",
                  "metrics:"):
        assert words in text, words


# ------------------------------------------------------------------------------------------------
# a shared tracking server, as teams run MLflow (issue 26)
# ------------------------------------------------------------------------------------------------

SERVER_START_S = 180.0  # mlflow server migrates its new store and starts uvicorn: 30-40 s on 2 busy cores


def _free_port() -> int:
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    """End the server's whole process group (the mlflow CLI and its uvicorn workers): SIGTERM, then
    SIGKILL after 20 s."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=20)
    except ProcessLookupError:
        pass


def _start_server(root: Path) -> tuple[subprocess.Popen, str]:
    """``mlflow server`` on 127.0.0.1 at a free port, its store and served artifacts under ``root``;
    returns it once ``/health`` answers (within :data:`SERVER_START_S`)."""
    import requests
    port = _free_port()
    log = open(root / "server.log", "w")
    proc = subprocess.Popen([sys.executable, "-m", "mlflow", "server", "--host", "127.0.0.1", "--port", str(port),
                             "--backend-store-uri", f"sqlite:///{root / 'server.db'}", "--serve-artifacts",
                             "--artifacts-destination", str(root / "artifacts"), "--workers", "1"],
                            cwd=root, env={**os.environ, "OMP_NUM_THREADS": "1"}, stdout=log,
                            stderr=subprocess.STDOUT, start_new_session=True)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + SERVER_START_S
    try:
        while True:
            if proc.poll() is not None:
                raise AssertionError(f"mlflow server exited {proc.returncode}:\n"
                                     f"{(root / 'server.log').read_text()[-3000:]}")
            try:
                if requests.get(url + "/health", timeout=2).status_code == 200:
                    return proc, url
            except requests.RequestException:
                pass
            if time.monotonic() > deadline:
                raise AssertionError(f"mlflow server did not answer within {SERVER_START_S:.0f} s:\n"
                                     f"{(root / 'server.log').read_text()[-3000:]}")
            time.sleep(0.5)
    except BaseException:
        _stop(proc)
        raise


def _run_until_warned(args, cwd: Path, marker: str, timeout: float = 300):
    """Run the CLI ``args``; (seconds until a stderr line holding ``marker`` appeared or None,
    the process, its stderr)."""
    import threading
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, *args], cwd=cwd, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    seen, lines = [], []

    def read():
        for line in proc.stderr:
            lines.append(line)
            if marker in line and not seen:
                seen.append(time.monotonic() - t0)
    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        proc.wait(timeout=timeout)
    finally:
        _stop(proc)
    reader.join(timeout=10)
    return (seen[0] if seen else None), proc, "".join(lines)


@pytest.mark.slow  # starts a real mlflow server (30-40 s), then a 2-job sweep, the report and the atlas against it
def test_a_sweep_the_report_and_the_atlas_against_a_real_mlflow_server(tmp_path_factory, tmp_path):
    root = tmp_path / "server"
    root.mkdir()
    proc, url = _start_server(root)
    try:
        sweep = tmp_path / "sweep"
        out = cli(["-m", "acopfbench", "-m", "seed=0,1", "case=22", "data.n_samples=40", "data.certificate=false",
                   "model.max_epochs=3", f"hydra.sweep.dir={sweep}", f"data.cache_dir={shared_cache(tmp_path_factory)}",
                   f"tracking.uri={url}"], cwd=tmp_path)
        assert out.returncode == 0, out.stderr[-3000:]
        assert "is unreachable" not in out.stderr
        client, runs = all_runs(url)
        parent = next(r for r in runs if r.data.tags.get("acopfbench.kind") == "sweep")
        jobs = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == parent.info.run_id]
        assert parent.info.status == "FINISHED" and (sweep / PARENT_FILE).read_text().strip() == parent.info.run_id
        assert sorted(r.data.params["seed"] for r in jobs) == ["0", "1"]
        assert all(r.info.status == "FINISHED" for r in jobs)
        for r in jobs:  # the artifacts went through the server, to its destination
            assert r.info.artifact_uri.startswith("mlflow-artifacts:/")
            assert "metrics.json" in {a.path for a in client.list_artifacts(r.info.run_id)}
        assert any(root.joinpath("artifacts").rglob("metrics.json"))
        assert not (tmp_path / "runs").exists() and not (tmp_path / "mlruns").exists()

        report = tmp_path / "report"
        out = cli(["-m", "acopfbench.report", f"tracking.uri={url}", f"report.out_dir={report}",
                   f"report.sweep={parent.info.run_id}", "report.n_boot=20", f"hydra.run.dir={tmp_path / 'hydra'}"],
                  cwd=tmp_path)
        assert out.returncode == 0, out.stderr[-3000:]
        assert "2 runs, 1 points (1 with 2 seeds)" in out.stdout
        assert (report / "REPORT.md").is_file() and (report / "LEADERBOARD.md").is_file()
        assert "report/REPORT.md" in {a.path for a in client.list_artifacts(parent.info.run_id, "report")}

        atlas = tmp_path / "atlas"
        out = cli(["-m", "acopfbench.atlas", f"tracking.uri={url}", f"report.sweep={parent.info.run_id}",
                   f"report.out_dir={atlas}", "certify=false"], cwd=tmp_path)
        assert out.returncode == 0, out.stderr[-3000:]
        assert "| case22loop |" in (atlas / "ATLAS.md").read_text()
    finally:
        _stop(proc)

    # the server stopped: a run says so in one line within 30 s and still writes its results
    assert proc.poll() is not None
    run_dir = tmp_path / "after"
    seconds, run, err = _run_until_warned(
        ["-m", "acopfbench", "case=22", "data.n_samples=40", "data.certificate=false", "model.max_epochs=3",
         f"hydra.run.dir={run_dir}", f"data.cache_dir={shared_cache(tmp_path_factory)}", f"tracking.uri={url}"],
        tmp_path, "is unreachable")
    assert run.returncode == 0, err[-3000:]
    print(f"server stopped: the run's one line after {seconds:.1f} s")  # shown with pytest -s
    assert seconds is not None and seconds < 30, err[-3000:]
    line = _one_warning(err, url)
    assert f"no MLflow tracking server answers at {url} (Connection refused" in line
    assert json.loads((run_dir / "metrics.json").read_text())["n_test"] == 4
