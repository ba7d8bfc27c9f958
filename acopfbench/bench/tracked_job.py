"""One tracked job: the MLflow run around :func:`acopfbench.bench.experiment.run_job`, and how it ends.

* finished: FINISHED, with the run's context as params, its metrics and every artifact;
* an :class:`~acopfbench.core.errors.InputError` (bad case, setting, damaged cache): FAILED (traceback
  in ``error.txt``) and one line on stderr; a single run re-raises it (the entry point exits with
  status 2), in a multirun the sweep goes on;
* any other error: FAILED; a single run re-raises (Hydra prints it), a multirun goes on;
* SIGINT (Ctrl-C) or SIGTERM (a scheduler): KILLED, with what was finished kept in the run
  directory (``interrupted.txt`` says where it stopped) and logged as artifacts; exit status 130
  or 143 (:func:`acopfbench.app.cli.run_entry`).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import signal
import sys
import time
import traceback
from pathlib import Path
from typing import Callable

from omegaconf import OmegaConf

from acopfbench.core.progress import Interrupted, check_interrupt, install_signal_handlers, metric_sink, signal_received
from acopfbench.tracking.provenance import environment, standard_tags
from acopfbench.tracking.tracker import Tracker, flatten, parent_run_id

log = logging.getLogger("acopfbench")

#: The metrics shown in the one line a finished run prints.
SHOWN = ("cost_ratio_mean", "global_rate", "convergence_rate", "speedup_vs_random_mean", "pf_cost_ratio_mean")


def case_label(case: str) -> str:
    """The network's name for run names: a bundled alias as given, a path by its file name."""
    c = str(case)
    return Path(c).stem if c.endswith(".m") or "/" in c or os.sep in c else c


def run_name(cfg) -> str:
    return f"{case_label(cfg.case)}-{cfg.method.name}-lf{float(cfg.local_frac):.2f}-s{cfg.seed}"


def config_hash(cfg) -> str:
    """A digest of the run's resolved configuration, without the keys that do not change its results
    (``tracking``, ``parallel``, ``progress``, ``data.cache_dir``): equal for a rerun of the same job."""
    c = OmegaConf.to_container(cfg, resolve=True)
    for k in ("tracking", "parallel", "progress"):
        c.pop(k, None)
    (c.get("data") or {}).pop("cache_dir", None)
    return hashlib.sha1(json.dumps(c, sort_keys=True, default=str).encode()).hexdigest()[:20]


def finished_before(tr: Tracker, digest: str):
    """A FINISHED job run of the tracker's experiment with configuration digest ``digest``, or None."""
    if not (tr.enabled and tr.client is not None):
        return None
    try:
        runs = tr.client.search_runs([tr.experiment_id], f"tags.`acopfbench.config_hash` = '{digest}' and "
                                                         "attributes.status = 'FINISHED'", max_results=1)
    except Exception:
        return None
    return runs[0] if runs else None


def tracked_run(cfg, run_dir: Path, multirun: bool, work: Callable, check: Callable[[], None] = lambda: None,
                overrides: list[str] | None = None):
    """Run ``work()`` (-> :class:`~acopfbench.bench.experiment.RunOutcome`) as one MLflow run: ``check()``
    first, then the flattened config, the method's package and version and the environment as
    params, metrics as they are produced; ends the run as the module's docstring says.  Returns the
    metrics, or None for a failed job of a multirun.  With ``tracking.skip_finished`` a job whose
    configuration matches a FINISHED run is not run again: that run's metrics are returned.
    ``overrides``: the job's command-line overrides (tag ``acopfbench.overrides``)."""
    install_signal_handlers()
    name = run_name(cfg)
    tr = Tracker(cfg.tracking.enabled, cfg.tracking.uri, cfg.tracking.experiment, cfg.tracking.artifact_location)
    digest = config_hash(cfg)
    done = finished_before(tr, digest) if cfg.tracking.get("skip_finished") else None
    if done is not None:
        print(f"[acopfbench] {name}: skipped, finished before as run {done.info.run_id} (tracking.skip_finished=true)")
        return dict(done.data.metrics)
    log.info("run %s: case=%s method=%s local_frac=%s seed=%s; run directory %s", name, cfg.case, cfg.method.name,
             cfg.local_frac, cfg.seed, run_dir)
    tags = {**standard_tags(cfg), "run_dir": str(run_dir), "acopfbench.kind": "job", "acopfbench.config_hash": digest}
    if overrides is not None:
        tags["acopfbench.overrides"] = " ".join(overrides)
    tr.start(run_name=name, tags=tags, parent_id=parent_run_id())
    if tr.run_id:
        log.info("tracked in MLflow at %s: experiment %r, run %s", cfg.tracking.uri, cfg.tracking.experiment,
                 tr.run_id)
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    try:
        with metric_sink(tr.sink):
            check()
            resolved = OmegaConf.to_container(cfg, resolve=True)
            tr.log_params({**{k: v for k, v in flatten(resolved).items() if not k.startswith("grid")},
                           **method_provenance(str(cfg.method.name)), **environment()})
            outcome = work()
            check_interrupt()  # a signal swallowed by the last solve
    except BaseException as exc:
        return _failed(exc, tr, name, run_dir, multirun)
    _finished(tr, name, run_dir, cfg, outcome)
    return outcome.metrics


def method_provenance(name: str) -> dict:
    """Params naming who provides the method: ``method_package`` and ``method_package_version``
    (acopfbench's own for a built-in, the distribution's for a plugin's)."""
    from acopfbench.learning.methods import method_origin
    pkg, ver = method_origin(name)
    return {"method_package": pkg, "method_package_version": ver}


def _finished(tr: Tracker, name: str, run_dir: Path, cfg, outcome) -> None:
    metrics, ctx = outcome.metrics, outcome.context
    tr.log_params({"method": cfg.method.name, "dataset_key": ctx["dataset_key"],
                   "network_fingerprint": ctx["network_fingerprint"], "package_version": ctx["package_version"],
                   "n_samples": ctx["n_samples"], "variation": ctx["variation"], "network": ctx["case"],
                   **{f"ipopt.{k}": v for k, v in ctx["ipopt_options"].items()}})
    tr.set_tag("network", ctx["case"])
    tr.log_metrics(metrics)
    tr.log_artifacts(run_dir)
    tr.end("FINISHED")
    log.info("run %s metrics: %s", name, ", ".join(f"{k}={v:.6g}" for k, v in sorted(metrics.items())
                                                   if isinstance(v, float)))
    shown = ", ".join(f"{k}={metrics[k]:.4g}" for k in SHOWN if isinstance(metrics.get(k), float))
    print(f"[acopfbench] {name}: {shown}  ->  {run_dir}")


def _failed(exc: BaseException, tr: Tracker, name: str, run_dir: Path, multirun: bool):
    """End the run KILLED (a signal: re-raised) or FAILED (None in a multirun, else re-raised)."""
    signum = exc.signum if isinstance(exc, Interrupted) else signal_received()
    if isinstance(exc, KeyboardInterrupt) or signum is not None:
        signum = signum or signal.SIGINT
        sig = signal.Signals(signum).name
        (run_dir / "interrupted.txt").write_text(f"interrupted by {sig} at {time.strftime('%Y-%m-%dT%H:%M:%S')}"
                                                 f"\n\n{traceback.format_exc()}")
        log.warning("run %s interrupted by %s: ending it as KILLED (run directory %s)", name, sig, run_dir)
        tr.set_tag("acopfbench.interrupted", sig)
        tr.log_artifacts(run_dir)
        tr.end("KILLED")
        if isinstance(exc, KeyboardInterrupt):
            raise
        raise Interrupted(signum) from exc  # a signal that surfaced as another error (inside IPOPT)
    (run_dir / "error.txt").write_text(traceback.format_exc())
    tr.set_tag("error", f"{type(exc).__name__}: {exc}"[:5000])
    tr.log_artifacts(run_dir)
    tr.end("FAILED")
    log.error("run %s FAILED: %s: %s", name, type(exc).__name__, exc)
    print(f"[acopfbench] run {name} FAILED: {type(exc).__name__}: {exc} (see {run_dir / 'error.txt'})",
          file=sys.stderr)
    if multirun and isinstance(exc, Exception):
        return None
    raise
