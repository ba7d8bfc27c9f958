"""What a sweep's summary (``summary.csv``, :mod:`acopfbench.tracking.sweep_parent`) is read from.

* The sweep's plan, :data:`PLAN_FILE` in the sweep directory: every job the sweep will launch (its
  overrides, and the case, method, local_frac and seed the summary lists), written when the sweep
  starts (:func:`write_plan`), before anything can stop it, with a token naming this sweep.  A job
  of the plan that left no run directory is listed :data:`NOT_STARTED` (the sweep was ended early
  by a signal, a scheduler's time limit or a crash).
* Each job's status, :data:`STATUS_FILE` in its run directory (:func:`write_status`): ``RUNNING``
  when it starts, then ``FINISHED``, ``FAILED`` or ``KILLED`` with the reason, the MLflow run id,
  the sweep's token and the summary's metrics, written together with the status of its MLflow run
  (:mod:`acopfbench.bench.tracked_job`), so that the summary and MLflow say the same.
"""

from __future__ import annotations

import json
import logging
import os
import time
import uuid
from pathlib import Path

log = logging.getLogger(__name__)

PLAN_FILE = "jobs.json"
STATUS_FILE = "status.json"
NOT_STARTED = "NOT_STARTED"
#: The statuses a job's run ends with (MLflow's own names).
TERMINAL = ("FINISHED", "FAILED", "KILLED")
#: The metrics the summary lists, kept in the status file.
SUMMARY_METRICS = ("cost_ratio_mean", "global_rate", "ipopt_time_median_s")
#: The values of a job the summary lists beside its metrics, read from its overrides where given.
SUMMARY_KEYS = ("case", "method", "local_frac", "seed")


def _write_json(path: Path, obj: dict) -> None:
    """``obj`` as JSON at ``path``, replaced in one step (a reader never sees half a file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(obj, indent=1, default=str))
    os.replace(tmp, path)


def _read_json(path: Path) -> dict | None:
    try:
        obj = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return obj if isinstance(obj, dict) else None


def job_values(overrides: list[str], base) -> dict:
    """The summary's values of a job (:data:`SUMMARY_KEYS`): from its overrides where they set one
    (``method=x`` or ``method.name=x`` for the method), else from the sweep's config ``base``."""
    given = {}
    for o in overrides:
        key, _, value = o.lstrip("+~").partition("=")
        given[key] = value
    out = {"case": given.get("case", base.get("case")),
           "method": given.get("method.name", given.get("method", _select(base, "method.name"))),
           "local_frac": given.get("local_frac", base.get("local_frac")),
           "seed": given.get("seed", base.get("seed"))}
    for k, kind in (("local_frac", float), ("seed", int)):
        try:
            out[k] = kind(out[k])
        except (TypeError, ValueError):
            pass
    return {k: (None if v is None else v if isinstance(v, (int, float)) else str(v)) for k, v in out.items()}


def _select(cfg, key: str):
    node = cfg
    for part in key.split("."):
        try:
            node = node.get(part)
        except AttributeError:
            return None
        if node is None:
            return None
    return node


def write_plan(sweep_dir: str | Path, jobs: list[list[str]], base) -> str:
    """Write the plan of a sweep (:data:`PLAN_FILE`): ``jobs`` (each job's overrides, in launch
    order) with their summary values (:func:`job_values`, ``base`` the sweep's config); returns the
    sweep's token."""
    token = uuid.uuid4().hex
    _write_json(Path(sweep_dir) / PLAN_FILE, {
        "sweep": token, "written": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "jobs": [{"index": i, "overrides": list(o), **job_values(list(o), base)} for i, o in enumerate(jobs)]})
    return token


def read_plan(sweep_dir: str | Path) -> dict | None:
    """The plan of the sweep in ``sweep_dir`` (None where there is none)."""
    plan = _read_json(Path(sweep_dir) / PLAN_FILE)
    return plan if plan is not None and isinstance(plan.get("jobs"), list) else None


def sweep_token() -> str | None:
    """The token of the sweep this process runs a job of (a Hydra multirun job), or None."""
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode
        hc = HydraConfig.get()
        if hc.mode != RunMode.MULTIRUN:
            return None
        plan = read_plan(hc.sweep.dir)
        return None if plan is None else plan.get("sweep")
    except Exception:
        return None


def write_status(run_dir: str | Path, status: str, reason: str | None = None, run_id: str | None = None,
                 sweep: str | None = None, metrics: dict | None = None, **extra) -> None:
    """Record in ``run_dir`` (:data:`STATUS_FILE`) how its job stands: ``status`` (``RUNNING`` or
    one of :data:`TERMINAL`), the reason, the MLflow run id, the sweep's token and the summary's
    metrics (:data:`SUMMARY_METRICS` of ``metrics``)."""
    shown = {k: metrics.get(k) for k in SUMMARY_METRICS} if metrics else {}
    _write_json(Path(run_dir) / STATUS_FILE, {"status": status, "reason": reason, "run_id": run_id, "sweep": sweep,
                                              "metrics": shown, "time": time.strftime("%Y-%m-%dT%H:%M:%S"), **extra})


def read_status(run_dir: str | Path) -> dict | None:
    """The status record of ``run_dir`` (:func:`write_status`), or None where it has none."""
    st = _read_json(Path(run_dir) / STATUS_FILE)
    return st if st is not None and isinstance(st.get("status"), str) else None
