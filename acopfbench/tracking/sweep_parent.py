"""A Hydra multirun as one MLflow parent run with one child run per job (:class:`SweepCallback`),
and the sweep's summary table (``summary.csv``: job, case, method, local_frac, seed, cost ratio,
global rate, IPOPT median time, status) written when it ends.  A sweep in which a job failed ends
its parent run FAILED, tagged with the count (``acopfbench.jobs_failed``), and :func:`last_sweep`
tells the entry point, which exits non-zero.  An interrupted or crashed sweep is ended by
:func:`close_open_sweep` (parent run KILLED or FAILED, children left RUNNING KILLED), and so is one
interrupted as it starts, before its parent run exists or while it is made.  A job that did not
finish is never listed RUNNING once its sweep is over: FAILED, or KILLED after a signal; a job of
the sweep's plan that never started (the sweep ended early) is listed NOT_STARTED.  Each job's
status in the summary is the one its MLflow run ended with: both are written together
(:mod:`acopfbench.tracking.sweep_jobs`), and when the sweep ends they are reconciled
(:func:`reconcile`)."""

from __future__ import annotations

import atexit
import json
import logging
from dataclasses import dataclass
from pathlib import Path

from acopfbench.core.progress import install_signal_handlers, signals_deferred
from acopfbench.tracking.provenance import environment, source_tags
from acopfbench.tracking.sweep_jobs import (NOT_STARTED, PLAN_FILE, TERMINAL, read_plan, read_status, write_plan,
                                           write_status)
from acopfbench.tracking.tracker import PARENT_FILE, SUMMARY_FILE, Tracker, _retry

log = logging.getLogger(__name__)


try:
    from hydra.experimental.callback import Callback
except ImportError:  # pragma: no cover
    Callback = object


class SweepCallback(Callback):
    """Hydra callback: one MLflow parent run per multirun sweep, terminated when the sweep ends
    (with the sweep's summary table, ``summary.csv``, as its artifact); an interrupted sweep
    (SIGINT, SIGTERM) ends it as KILLED, with any child run left RUNNING.  The sweep's plan (every
    job it will launch, :mod:`acopfbench.tracking.sweep_jobs`) is written first, so that a sweep
    ended before its last job lists the jobs that never started."""

    def on_multirun_start(self, config, **kwargs) -> None:
        install_signal_handlers()
        sweep_dir = Path(config.hydra.sweep.dir)
        sweep_dir.mkdir(parents=True, exist_ok=True)
        from acopfbench.tracking.grid_sweeper import plan_jobs  # Hydra's sweeper classes, only for a sweep
        jobs = plan_jobs(config)
        try:
            if jobs is not None:
                write_plan(sweep_dir, jobs, config)
            else:
                (sweep_dir / PLAN_FILE).unlink(missing_ok=True)  # an earlier sweep's, in this folder
        except Exception:  # the sweep runs without its plan (no NOT_STARTED rows)
            log.warning("could not write the sweep's plan %s", sweep_dir / PLAN_FILE, exc_info=True)
        _open_sweep(None, sweep_dir)  # from here an interrupted sweep still writes its summary
        tr = config.get("tracking")
        if tr is None or not tr.enabled:
            return
        t = Tracker(True, tr.uri, tr.experiment, tr.get("artifact_location"))
        with signals_deferred():  # the parent run created and kept as open, or neither
            rid = t.start(run_name=f"sweep {sweep_dir.name}", tags={**source_tags(),
                                                                    "acopfbench.sweep_dir": str(sweep_dir.resolve()),
                                                                    "acopfbench.kind": "sweep",
                                                                    "launcher": _launcher_name(config)})
            if rid:
                _open_sweep(t, sweep_dir)
                (sweep_dir / PARENT_FILE).write_text(rid)
            else:  # an earlier sweep's, in this folder: not this sweep's parent
                (sweep_dir / PARENT_FILE).unlink(missing_ok=True)
        if rid:
            overrides = list(config.hydra.overrides.task)
            t.log_params({"overrides": " ".join(overrides), **environment()})

    def on_multirun_end(self, config, **kwargs) -> None:
        sweep_dir = Path(config.hydra.sweep.dir)
        opened_here = str(sweep_dir) in _OPEN_SWEEPS
        t = _OPEN_SWEEPS.pop(str(sweep_dir), None)
        if not opened_here:  # opened by another process: its parent run from the sweep folder
            tr = config.get("tracking")
            f = sweep_dir / PARENT_FILE
            if tr is not None and tr.enabled and f.exists():
                t = Tracker(True, tr.uri, tr.experiment)
                t.run_id = f.read_text().strip()
        # the sweep is over: no job still runs
        _close(t, sweep_dir, unfinished="FAILED", status=None)


def _close(t, sweep_dir: Path, unfinished: str, status: str | None) -> "SweepOutcome":
    """End a sweep: its child runs still RUNNING end as their run directory says or as
    ``unfinished`` (:func:`reconcile`), its summary is written from the same statuses and logged to
    the parent run, which ends ``status`` (None: FAILED where a job did not finish, else FINISHED)."""
    if t is not None and t.enabled and t.run_id:
        try:
            reconcile(t, sweep_dir, unfinished)
        except Exception:  # the summary must still be written
            log.warning("could not reconcile the sweep's child runs with their run directories", exc_info=True)
    table = None
    try:
        table = write_summary(sweep_dir, unfinished=unfinished)
    except Exception:  # the summary must not turn a finished sweep into a failed one
        log.warning("could not write the sweep's summary", exc_info=True)
    outcome = _record_outcome(sweep_dir, table)
    if t is None or not t.enabled or not t.run_id:
        return outcome
    t.log_metrics({"jobs": outcome.jobs, "jobs_failed": outcome.failed, "jobs_killed": outcome.killed,
                   "jobs_not_started": outcome.not_started})
    t.set_tag("acopfbench.jobs_failed", str(outcome.unfinished))
    if table is not None:
        t.log_artifact(sweep_dir / SUMMARY_FILE)
    for name in ("multirun.yaml", PLAN_FILE):
        if (sweep_dir / name).exists():
            t.log_artifact(sweep_dir / name)
    t.end(status or ("FAILED" if outcome.unfinished else "FINISHED"))
    return outcome


def _child_runs(t, parent_id: str) -> list:
    runs, token = [], None
    while True:
        page = _retry(t.client.search_runs, [t.experiment_id], f"tags.mlflow.parentRunId = '{parent_id}'",
                      max_results=1000, page_token=token)
        runs += list(page)
        token = getattr(page, "token", None)
        if not token:
            return runs


def reconcile(t, sweep_dir: Path, unfinished: str) -> None:
    """Make each child run of the sweep's parent ``t`` and its run directory's status record
    (:func:`~acopfbench.tracking.sweep_jobs.write_status`) say the same: a run still RUNNING ends
    as its record says where that is final (the process stopped between the two writes), else as
    ``unfinished`` (FAILED, or KILLED after a signal), recorded in its directory too; a final run
    whose record says otherwise has the record set to MLflow's status (the run's record)."""
    plan = read_plan(sweep_dir)
    token = plan.get("sweep") if plan else None
    for r in _child_runs(t, t.run_id):
        run_dir = r.data.tags.get("run_dir")
        st = read_status(run_dir) if run_dir else None
        status = r.info.status
        if status not in TERMINAL:  # RUNNING, SCHEDULED: the job stopped without ending its run
            final = st["status"] if st is not None and st["status"] in TERMINAL else unfinished
            _retry(t.client.set_terminated, r.info.run_id, status=final)
            if run_dir and (st is None or st["status"] != final):
                write_status(run_dir, final, reason=f"the sweep ended ({unfinished}) with the job's run still open",
                             run_id=r.info.run_id, sweep=(st or {}).get("sweep", token),
                             metrics=(st or {}).get("metrics"))
            log.info("job run %s (%s) ended as %s with its sweep", r.info.run_name, r.info.run_id, final)
        elif run_dir and st is not None and st["status"] != status and st.get("run_id") in (None, r.info.run_id):
            write_status(run_dir, status, reason=f"as MLflow records it (the run directory said {st['status']})",
                         run_id=r.info.run_id, sweep=st.get("sweep", token), metrics=st.get("metrics"))
            log.warning("job run %s: MLflow says %s, its run directory said %s; the summary says %s",
                        r.info.run_name, status, st["status"], status)


@dataclass
class SweepOutcome:
    """How a sweep's jobs ended (from its summary table)."""

    sweep_dir: Path
    jobs: int
    failed: int
    killed: int
    not_started: int = 0

    @property
    def unfinished(self) -> int:
        return self.failed + self.killed + self.not_started

    def describe(self) -> str:
        later = f", {self.not_started} {NOT_STARTED}" if self.not_started else ""
        return (f"{self.unfinished} of {self.jobs} jobs of the sweep did not finish ({self.failed} FAILED, "
                f"{self.killed} KILLED{later}; {self.sweep_dir / SUMMARY_FILE})")


_LAST_SWEEP: list[SweepOutcome] = []


def _record_outcome(sweep_dir: Path, table) -> SweepOutcome:
    n = 0 if table is None else len(table)
    status = [] if table is None else list(table.status)
    outcome = SweepOutcome(sweep_dir, n, status.count("FAILED"), status.count("KILLED"), status.count(NOT_STARTED))
    _LAST_SWEEP[:] = [outcome]
    return outcome


def last_sweep() -> SweepOutcome | None:
    """The outcome of the last sweep this process ended (None when it ran none)."""
    return _LAST_SWEEP[0] if _LAST_SWEEP else None


def _launcher_name(config) -> str:
    try:
        return str(config.hydra.launcher._target_).rsplit(".", 1)[-1]
    except Exception:
        return "?"


# sweeps this process opened and has not ended: sweep dir -> their parent run's tracker (None
# while it has none: tracking off, or the parent run not yet created)
_OPEN_SWEEPS: dict[str, object] = {}


def _open_sweep(t, sweep_dir: Path) -> None:
    if not _OPEN_SWEEPS and not _ATEXIT:
        atexit.register(close_open_sweep, "FAILED")
        _ATEXIT.append(True)
    _OPEN_SWEEPS[str(sweep_dir)] = t


_ATEXIT: list[bool] = []


def close_open_sweep(status: str = "KILLED") -> None:
    """End every sweep this process opened and did not end (an interrupted or crashed sweep): its
    parent run with ``status``, its child runs still RUNNING (jobs stopped with it) as KILLED
    (FAILED for a crash), and the summary of its jobs written and logged first, the jobs that never
    started listed as such."""
    while _OPEN_SWEEPS:
        key, t = _OPEN_SWEEPS.popitem()
        try:
            _close(t, Path(key), unfinished="KILLED" if status == "KILLED" else "FAILED", status=status)
        except Exception:
            log.debug("could not end the sweep %s", key, exc_info=True)
        log.warning("sweep %s ended as %s", key, status)


SUMMARY_COLUMNS = ["job", "case", "method", "local_frac", "seed", "cost_ratio_mean", "global_rate",
                   "ipopt_time_median_s", "status", "run_dir"]


def sweep_summary(sweep_dir: str | Path, unfinished: str = "RUNNING"):
    """One row per job of a sweep (job, case, method, local_frac, seed, cost ratio, global rate,
    IPOPT median time, status, run dir).  A job directory's status is its status record's
    (:data:`~acopfbench.tracking.sweep_jobs.STATUS_FILE`, written with its MLflow run's status),
    RUNNING there being ``unfinished``; without a record (a job of an older version), FINISHED
    (``metrics.json``), FAILED (``error.txt``), KILLED (``interrupted.txt``), or ``unfinished`` for
    none of them (RUNNING while the sweep runs; FAILED or KILLED once it has ended, the job having
    stopped without a word).  Every job of the sweep's plan (:data:`PLAN_FILE`) without a directory
    of this sweep is a row too, NOT_STARTED; a directory left by an earlier sweep in the same folder
    is not listed."""
    import pandas as pd
    from omegaconf import OmegaConf
    sweep_dir = Path(sweep_dir)
    plan = read_plan(sweep_dir)
    token = plan.get("sweep") if plan else None
    rows, seen = [], []
    for d in sorted(sweep_dir.iterdir(), key=lambda p: (len(p.name), p.name)):
        cfg_file = d / ".hydra" / "config.yaml"
        if not d.is_dir() or not cfg_file.exists():
            continue
        st = read_status(d)
        if st is not None and token is not None and st.get("sweep") != token:
            continue  # an earlier sweep's job: this sweep did not start it
        # the job's own config.yaml (what it ran: with data.source, the folder's network) over Hydra's
        # (written before the job adopted the folder's settings)
        cfg = OmegaConf.load(d / "config.yaml" if (d / "config.yaml").is_file() else cfg_file)
        if st is not None:
            m = st.get("metrics") or {}
            status = unfinished if st["status"] == "RUNNING" else st["status"]
        else:
            m = json.loads((d / "metrics.json").read_text()) if (d / "metrics.json").exists() else {}
            status = ("FINISHED" if m else "FAILED" if (d / "error.txt").exists()
                      else "KILLED" if (d / "interrupted.txt").exists() else unfinished)
        seen.append(_overrides(d))
        rows.append({"job": d.name, "case": str(cfg.get("case")), "method": str(OmegaConf.select(cfg, "method.name")),
                     "local_frac": cfg.get("local_frac"), "seed": cfg.get("seed"),
                     "cost_ratio_mean": m.get("cost_ratio_mean"), "global_rate": m.get("global_rate"),
                     "ipopt_time_median_s": m.get("ipopt_time_median_s"), "status": status, "run_dir": str(d)})
    for job in (plan or {}).get("jobs", []):
        o = list(job.get("overrides") or [])
        if o in seen:
            seen.remove(o)
            continue
        rows.append({"job": str(job.get("index")), **{k: job.get(k) for k in ("case", "method", "local_frac", "seed")},
                     "cost_ratio_mean": None, "global_rate": None, "ipopt_time_median_s": None,
                     "status": NOT_STARTED, "run_dir": ""})
    rows.sort(key=lambda r: (len(r["job"]), r["job"]))
    return pd.DataFrame(rows, columns=SUMMARY_COLUMNS)


def _overrides(job_dir: Path) -> list[str] | None:
    """The overrides Hydra saved for a job (``.hydra/overrides.yaml``)."""
    try:
        import yaml
        got = yaml.safe_load((job_dir / ".hydra" / "overrides.yaml").read_text())
    except Exception:
        return None
    return [str(x) for x in got] if isinstance(got, list) else None


def format_summary(df) -> str:
    """The summary as a fixed-width text table (numbers to 4 significant digits)."""
    if not len(df):
        return "(no jobs)"
    shown = df.drop(columns=["run_dir"]).copy()
    for c in ("cost_ratio_mean", "global_rate", "ipopt_time_median_s"):
        shown[c] = [("-" if v is None or v != v else f"{float(v):.4g}") for v in shown[c]]
    return shown.to_string(index=False)


def write_summary(sweep_dir: str | Path, unfinished: str = "RUNNING"):
    """Write ``summary.csv`` into the sweep directory and print the table (the multirun's last
    output); returns the table, or None when the sweep has no job directories.  ``unfinished``: the
    status of a job that left no result (:func:`sweep_summary`)."""
    sweep_dir = Path(sweep_dir)
    if not sweep_dir.is_dir():
        return None
    df = sweep_summary(sweep_dir, unfinished)
    if not len(df):
        return None
    df.to_csv(sweep_dir / SUMMARY_FILE, index=False)
    n_ok = int((df.status == "FINISHED").sum())
    text = format_summary(df)
    log.debug("sweep summary (%d of %d jobs finished), %s:\n%s", n_ok, len(df), sweep_dir / SUMMARY_FILE, text)
    print(f"\nsweep {sweep_dir}: {n_ok} of {len(df)} jobs finished\n{text}\n(table: {sweep_dir / SUMMARY_FILE})",
          flush=True)
    return df
