"""A Hydra multirun as one MLflow parent run with one child run per job (:class:`SweepCallback`),
and the sweep's summary table (``summary.csv``: job, case, method, local_frac, seed, cost ratio,
global rate, IPOPT median time, status) written when it ends.  A sweep in which a job failed ends
its parent run FAILED, tagged with the count (``acopfbench.jobs_failed``), and :func:`last_sweep`
tells the entry point, which exits non-zero.  An interrupted or crashed sweep is ended by
:func:`close_open_sweep` (parent run KILLED or FAILED, children left RUNNING KILLED).  A job that
did not finish is never listed RUNNING once its sweep is over: FAILED, or KILLED after a signal."""

from __future__ import annotations

import atexit
import json
import logging
from dataclasses import dataclass
from pathlib import Path

from acopfbench.core.progress import install_signal_handlers
from acopfbench.tracking.provenance import environment, source_tags
from acopfbench.tracking.tracker import PARENT_FILE, SUMMARY_FILE, Tracker, _retry

log = logging.getLogger(__name__)


try:
    from hydra.experimental.callback import Callback
except ImportError:  # pragma: no cover
    Callback = object


class SweepCallback(Callback):
    """Hydra callback: one MLflow parent run per multirun sweep, terminated when the sweep ends
    (with the sweep's summary table, ``summary.csv``, as its artifact); an interrupted sweep
    (SIGINT, SIGTERM) ends it as KILLED, with any child run left RUNNING."""

    def on_multirun_start(self, config, **kwargs) -> None:
        install_signal_handlers()
        tr = config.get("tracking")
        if tr is None or not tr.enabled:
            return
        sweep_dir = Path(config.hydra.sweep.dir)
        sweep_dir.mkdir(parents=True, exist_ok=True)
        t = Tracker(True, tr.uri, tr.experiment, tr.get("artifact_location"))
        rid = t.start(run_name=f"sweep {sweep_dir.name}", tags={**source_tags(),
                                                                "acopfbench.sweep_dir": str(sweep_dir.resolve()),
                                                                "acopfbench.kind": "sweep",
                                                                "launcher": _launcher_name(config)})
        if rid:
            overrides = list(config.hydra.overrides.task)
            t.log_params({"overrides": " ".join(overrides), **environment()})
            (sweep_dir / PARENT_FILE).write_text(rid)
            _open_sweep(t, sweep_dir)

    def on_multirun_end(self, config, **kwargs) -> None:
        sweep_dir = Path(config.hydra.sweep.dir)
        table = None
        try:
            table = write_summary(sweep_dir, unfinished="FAILED")  # the sweep is over: no job still runs
        except Exception:  # the summary must not turn a finished sweep into a failed one
            log.warning("could not write the sweep's summary", exc_info=True)
        outcome = _record_outcome(sweep_dir, table)
        tr = config.get("tracking")
        f = sweep_dir / PARENT_FILE
        if tr is None or not tr.enabled or not f.exists():
            return
        t = Tracker(True, tr.uri, tr.experiment)
        t.run_id = f.read_text().strip()
        if t.enabled:
            t.log_metrics({"jobs": outcome.jobs, "jobs_failed": outcome.failed, "jobs_killed": outcome.killed})
            t.set_tag("acopfbench.jobs_failed", str(outcome.failed + outcome.killed))
            if table is not None:
                t.log_artifact(sweep_dir / SUMMARY_FILE)
            for name in ("multirun.yaml",):
                if (sweep_dir / name).exists():
                    t.log_artifact(sweep_dir / name)
        t.end("FAILED" if outcome.unfinished else "FINISHED")
        _OPEN_SWEEPS.pop(t.run_id, None)


@dataclass
class SweepOutcome:
    """How a sweep's jobs ended (from its summary table)."""

    sweep_dir: Path
    jobs: int
    failed: int
    killed: int

    @property
    def unfinished(self) -> int:
        return self.failed + self.killed

    def describe(self) -> str:
        return (f"{self.unfinished} of {self.jobs} jobs of the sweep did not finish ({self.failed} FAILED, "
                f"{self.killed} KILLED; {self.sweep_dir / SUMMARY_FILE})")


_LAST_SWEEP: list[SweepOutcome] = []


def _record_outcome(sweep_dir: Path, table) -> SweepOutcome:
    n = 0 if table is None else len(table)
    status = [] if table is None else list(table.status)
    outcome = SweepOutcome(sweep_dir, n, status.count("FAILED"), status.count("KILLED"))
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


# sweeps whose parent run this process opened and has not ended: run id -> (tracker, sweep dir)
_OPEN_SWEEPS: dict[str, tuple] = {}


def _open_sweep(t: Tracker, sweep_dir: Path) -> None:
    if not _OPEN_SWEEPS:
        atexit.register(close_open_sweep, "FAILED")
    _OPEN_SWEEPS[t.run_id] = (t, sweep_dir)


def close_open_sweep(status: str = "KILLED") -> None:
    """End every sweep parent run this process opened and did not end (an interrupted or crashed
    sweep) with ``status``, and its child runs still RUNNING (jobs stopped with it) as KILLED;
    the summary of the jobs that did finish is written and logged first."""
    while _OPEN_SWEEPS:
        rid, (t, sweep_dir) = _OPEN_SWEEPS.popitem()
        try:
            if write_summary(sweep_dir, unfinished="KILLED" if status == "KILLED" else "FAILED") is not None:
                t.log_artifact(sweep_dir / SUMMARY_FILE)
        except Exception:
            log.debug("summary of an interrupted sweep failed", exc_info=True)
        if t.enabled:
            try:
                for r in t.client.search_runs([t.experiment_id], f"tags.mlflow.parentRunId = '{rid}' "
                                                                 f"and attributes.status = 'RUNNING'"):
                    _retry(t.client.set_terminated, r.info.run_id, status="KILLED")
            except Exception:
                log.debug("could not end the children of sweep %s", rid, exc_info=True)
        t.end(status)
        log.warning("sweep %s ended as %s", sweep_dir, status)


SUMMARY_COLUMNS = ["job", "case", "method", "local_frac", "seed", "cost_ratio_mean", "global_rate",
                   "ipopt_time_median_s", "status", "run_dir"]


def sweep_summary(sweep_dir: str | Path, unfinished: str = "RUNNING"):
    """One row per job directory of a sweep (job, case, method, local_frac, seed, cost ratio,
    global rate, IPOPT median time, status), from each job's saved ``.hydra/config.yaml`` and
    ``metrics.json``: status FINISHED (metrics written), FAILED (``error.txt``), KILLED
    (``interrupted.txt``), or ``unfinished`` for none of them (RUNNING while the sweep runs;
    FAILED or KILLED once it has ended, the job having stopped without a word)."""
    import pandas as pd
    from omegaconf import OmegaConf
    rows = []
    for d in sorted(Path(sweep_dir).iterdir(), key=lambda p: (len(p.name), p.name)):
        cfg_file = d / ".hydra" / "config.yaml"
        if not d.is_dir() or not cfg_file.exists():
            continue
        cfg = OmegaConf.load(cfg_file)
        m = json.loads((d / "metrics.json").read_text()) if (d / "metrics.json").exists() else {}
        status = ("FINISHED" if m else "FAILED" if (d / "error.txt").exists()
                  else "KILLED" if (d / "interrupted.txt").exists() else unfinished)
        rows.append({"job": d.name, "case": str(cfg.get("case")), "method": str(OmegaConf.select(cfg, "method.name")),
                     "local_frac": cfg.get("local_frac"), "seed": cfg.get("seed"),
                     "cost_ratio_mean": m.get("cost_ratio_mean"), "global_rate": m.get("global_rate"),
                     "ipopt_time_median_s": m.get("ipopt_time_median_s"), "status": status, "run_dir": str(d)})
    return pd.DataFrame(rows, columns=SUMMARY_COLUMNS)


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
