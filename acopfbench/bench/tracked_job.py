"""One tracked job: the MLflow run around :func:`acopfbench.bench.experiment.run_job`, and how it ends.

* finished: FINISHED, with the run's context as params, its metrics and every artifact;
* an :class:`~acopfbench.core.errors.InputError` (bad case, setting, damaged cache; a method's own
  failure, :class:`~acopfbench.core.errors.MethodError`, ``sys.exit`` and a KeyboardInterrupt
  without a signal in its code included): FAILED (traceback in ``error.txt``) and one line on
  stderr; a single run re-raises it (the entry point exits with status 2), in a multirun the sweep
  goes on;
* any other error: FAILED; a single run re-raises (Hydra prints it), a multirun goes on (so does a
  ``SystemExit`` outside the method's code: FAILED, never an exit of the sweep);
* SIGINT (Ctrl-C) or SIGTERM (a scheduler): KILLED, with what was finished kept in the run
  directory (``interrupted.txt`` says where it stopped, ``config.yaml`` is written before MLflow is
  opened) and logged as artifacts; exit status 130 or 143 (:func:`acopfbench.app.cli.run_entry`).

The run directory's status record (``status.json``, :mod:`acopfbench.tracking.sweep_jobs`) is
written together with the MLflow run's status, so that a sweep's summary says what MLflow says; a
run that starts in a directory holding an earlier run's results removes them first
(:data:`RESULT_FILES`), so that a failed run leaves no stale ``metrics.json``.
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

from acopfbench.core.progress import (Interrupted, check_interrupt, install_signal_handlers, metric_sink,
                                     signal_received, signals_deferred)
from acopfbench.tracking.provenance import environment, standard_tags
from acopfbench.tracking.sweep_jobs import STATUS_FILE, sweep_token, write_status
from acopfbench.tracking.tracker import Tracker, flatten, parent_run_id

log = logging.getLogger("acopfbench")

#: The metrics shown in the one line a finished run prints.
SHOWN = ("cost_ratio_mean", "global_rate", "convergence_rate", "speedup_vs_random_mean", "pf_cost_ratio_mean")

#: What a run writes into its run directory as its results (and its end): removed when a run starts
#: in a directory that holds them from an earlier run (a reused ``hydra.run.dir``, a sweep rerun in
#: its own folder), so that nothing there describes another run.
RESULT_FILES = ("metrics.json", "context.json", "instances.parquet", "curves.csv", "weights.pt", "error.txt",
                "interrupted.txt", STATUS_FILE)


def case_label(case: str) -> str:
    """The network's name for run names: a bundled alias as given, a path by its file name."""
    c = str(case)
    return Path(c).stem if c.endswith(".m") or "/" in c or os.sep in c else c


def run_name(cfg) -> str:
    """``<case>[+<modifications>]-<method>-lf<local_frac>-s<seed>``."""
    from acopfbench.core.errors import ConfigError
    from acopfbench.grid.modify import label, normalise
    try:
        mods = normalise(cfg.get("modify"))
    except ConfigError:
        mods = []  # refused inside the run, where its error is recorded
    case = case_label(cfg.case) + (f"+{label(mods)}" if mods else "")
    return f"{case}-{cfg.method.name}-lf{float(cfg.local_frac):.2f}-s{cfg.seed}"


def config_hash(cfg) -> str:
    """A digest of the run's resolved configuration, without the keys that do not change its results
    (``tracking``, ``parallel``, ``progress``, ``data.cache_dir``, ``method.timeout_s``) and without
    the settings added since whose null is the behaviour before them (:data:`NULL_UNCHANGED`): equal
    for a rerun of the same job, and for a job run before those settings existed."""
    c = OmegaConf.to_container(cfg, resolve=True)
    for k in ("tracking", "parallel", "progress"):
        c.pop(k, None)
    (c.get("data") or {}).pop("cache_dir", None)
    (c.get("method") or {}).pop("timeout_s", None)  # a limit, not a setting: a finished run's results are the same
    _drop_null_unchanged(c)
    return hashlib.sha1(json.dumps(c, sort_keys=True, default=str).encode()).hexdigest()[:20]


#: Settings whose null (the default) is what every run did before they existed: left out of the
#: config's digest and of the MLflow params while null, so the runs made before them keep both.
NULL_UNCHANGED = ("data.test_sampler",)

#: Settings whose default value (not null) is what every run did before they existed: left out of
#: the digest and the params while at that value, for the same reason.
DEFAULT_UNCHANGED = {"data.topology": {"name": "fixed"}}


def _drop_null_unchanged(c: dict) -> dict:
    """``c`` (a resolved config, nested) without the :data:`NULL_UNCHANGED` keys that are null and
    the :data:`DEFAULT_UNCHANGED` keys at their default."""
    for key, default in [*((k, None) for k in NULL_UNCHANGED), *DEFAULT_UNCHANGED.items()]:
        node, leaf = key.rsplit(".", 1)
        parent = c
        for part in node.split("."):
            parent = parent.get(part) if isinstance(parent, dict) else None
        if isinstance(parent, dict) and leaf in parent and parent[leaf] == default:
            del parent[leaf]
    return c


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


class _Job:
    """One job's run as it goes: its tracker (None until MLflow is opened), run directory and
    sweep token, and whether its end is recorded."""

    def __init__(self, run_dir: Path, sweep: str | None):
        self.tr: Tracker | None = None
        self.run_dir, self.sweep = run_dir, sweep
        self.ended = False

    def status(self, status: str, reason: str | None = None, metrics: dict | None = None, **extra) -> None:
        write_status(self.run_dir, status, reason=reason, run_id=self.tr.run_id if self.tr else None,
                     sweep=self.sweep, metrics=metrics, **extra)

    def end(self, status: str, reason: str | None = None, metrics: dict | None = None) -> None:
        """The status record and the MLflow run's status, written together (a signal meanwhile is
        held until both are)."""
        if self.tr is not None:
            self.tr.flush()
        with signals_deferred():
            self.status(status, reason, metrics)
            if self.tr is not None:
                self.tr.end(status)
            self.ended = True


def clear_results(run_dir: Path) -> list[str]:
    """Remove an earlier run's results (:data:`RESULT_FILES`) from ``run_dir``; the names removed."""
    gone = []
    for name in RESULT_FILES:
        f = run_dir / name
        if f.is_file():
            f.unlink()
            gone.append(name)
    if gone:
        log.info("run directory %s held an earlier run's results: removed %s", run_dir, ", ".join(gone))
    return gone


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
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    job = _Job(run_dir, sweep_token() if multirun else None)
    # before MLflow is opened: a signal during its set-up still leaves the config (and interrupted.txt)
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    try:
        job.tr = tr = Tracker(cfg.tracking.enabled, cfg.tracking.uri, cfg.tracking.experiment,
                              cfg.tracking.artifact_location)
        digest = config_hash(cfg)
        done = finished_before(tr, digest) if cfg.tracking.get("skip_finished") else None
        if done is not None:
            print(f"[acopfbench] {name}: skipped, finished before as run {done.info.run_id} "
                  "(tracking.skip_finished=true)")
            write_status(run_dir, "FINISHED", reason=f"skipped: finished before as run {done.info.run_id}",
                         run_id=done.info.run_id, sweep=job.sweep, metrics=dict(done.data.metrics), skipped=True)
            job.ended = True
            return dict(done.data.metrics)
        clear_results(run_dir)
        job.status("RUNNING")
        log.info("run %s: case=%s method=%s local_frac=%s seed=%s; run directory %s", name, cfg.case, cfg.method.name,
                 cfg.local_frac, cfg.seed, run_dir)
        tags = {**standard_tags(cfg), "run_dir": str(run_dir), "acopfbench.kind": "job", "acopfbench.config_hash": digest}
        if overrides is not None:
            tags["acopfbench.overrides"] = " ".join(overrides)
        with signals_deferred():  # the run created and its id kept (and recorded), or neither
            tr.start(run_name=name, tags=tags, parent_id=parent_run_id())
            if tr.run_id:
                job.status("RUNNING")
        if tr.run_id:
            log.info("tracked in MLflow at %s: experiment %r, run %s", cfg.tracking.uri, cfg.tracking.experiment,
                     tr.run_id)
        with metric_sink(tr.sink):
            check()
            resolved = _drop_null_unchanged(OmegaConf.to_container(cfg, resolve=True))
            tr.log_params({**{k: v for k, v in flatten(resolved).items() if not k.startswith("grid")},
                           **method_provenance(str(cfg.method.name)), **environment()})
            outcome = work()
            check_interrupt()  # a signal swallowed by the last solve
            _finished(job, name, run_dir, cfg, outcome)
    except BaseException as exc:
        return _failed(exc, job, name, run_dir, multirun)
    return outcome.metrics


def method_provenance(name: str) -> dict:
    """Params naming who provides the method: ``method_package`` and ``method_package_version``
    (acopfbench's own for a built-in, the distribution's for a plugin's)."""
    from acopfbench.learning.methods import method_origin
    pkg, ver = method_origin(name)
    return {"method_package": pkg, "method_package_version": ver}


def _finished(job: _Job, name: str, run_dir: Path, cfg, outcome) -> None:
    tr = job.tr
    metrics, ctx = outcome.metrics, outcome.context
    tr.log_params({"method": cfg.method.name, "dataset_key": ctx["dataset_key"],
                   "network_fingerprint": ctx["network_fingerprint"], "package_version": ctx["package_version"],
                   "n_samples": ctx["n_samples"], "variation": ctx["variation"], "network": ctx["case"],
                   "sampler": ctx["sampler"]["kind"], "samples_infeasible": ctx["samples_infeasible"],
                   "samples_multiple_optima": ctx["samples_multiple_optima"],
                   **{f"sampler.{k}": v for k, v in ctx["sampler"].items() if k != "kind"},
                   **topology_params(ctx), **ood_params(ctx),
                   **{f"ipopt.{k}": v for k, v in ctx["ipopt_options"].items()}})
    tr.set_tag("network", ctx["case"])
    tr.log_metrics(metrics)
    tr.log_artifacts(run_dir)
    job.end("FINISHED", metrics=metrics)
    log.info("run %s metrics: %s", name, ", ".join(f"{k}={v:.6g}" for k, v in sorted(metrics.items())
                                                   if isinstance(v, float)))
    shown = ", ".join(f"{k}={metrics[k]:.4g}" for k in SHOWN if isinstance(metrics.get(k), float))
    print(f"[acopfbench] {name}: {shown}  ->  {run_dir}")


def topology_params(ctx: dict) -> dict:
    """The run's topology params: ``topology`` (``fixed``, ``n-1``, ``n-1-gen``) and, where it
    varies, ``topology.element`` and ``topology.n_eligible`` (the elements it may take out)."""
    t = ctx.get("topology") or {"kind": "fixed"}
    out = {"topology": t["kind"]}
    if t["kind"] != "fixed":
        out.update({"topology.element": t.get("element"), "topology.n_eligible": len(t.get("eligible") or [])})
    return out


def ood_params(ctx: dict) -> dict:
    """An out-of-distribution run's params (``data.test_sampler``): ``test_sampler`` (the test loads'
    sampler), ``test_sampler.<parameter>`` (its seed included) and ``test_dataset_key``; none for an
    in-distribution run, whose params are those of every run before the setting."""
    t = ctx.get("test_sampler")
    if not t:
        return {}
    return {"test_sampler": t["kind"], **{f"test_sampler.{k}": v for k, v in t.items() if k != "kind"},
            "test_dataset_key": ctx["test_dataset_key"]}


def _failed(exc: BaseException, job: _Job, name: str, run_dir: Path, multirun: bool):
    """End the run KILLED (a signal: re-raised) or FAILED (None in a multirun, else re-raised); a
    run already ended (a signal just after its end was recorded) is left as it is."""
    tr = job.tr
    signum = exc.signum if isinstance(exc, Interrupted) else signal_received()
    if isinstance(exc, KeyboardInterrupt) or signum is not None:
        signum = signum or signal.SIGINT
        sig = signal.Signals(signum).name
        if not job.ended:
            (run_dir / "interrupted.txt").write_text(f"interrupted by {sig} at {time.strftime('%Y-%m-%dT%H:%M:%S')}"
                                                     f"\n\n{traceback.format_exc()}")
            log.warning("run %s interrupted by %s: ending it as KILLED (run directory %s)", name, sig, run_dir)
            if tr is not None:
                tr.set_tag("acopfbench.interrupted", sig)
                tr.log_artifacts(run_dir)
            job.end("KILLED", reason=f"interrupted by {sig}")
        if isinstance(exc, KeyboardInterrupt):
            raise
        raise Interrupted(signum) from exc  # a signal that surfaced as another error (inside IPOPT)
    if job.ended:
        raise
    reason = " ".join(f"{type(exc).__name__}: {exc}".split())
    (run_dir / "error.txt").write_text(traceback.format_exc())
    if tr is not None:
        tr.set_tag("error", f"{type(exc).__name__}: {exc}"[:5000])
        tr.log_artifacts(run_dir)
    job.end("FAILED", reason=reason[:2000])
    log.error("run %s FAILED: %s: %s", name, type(exc).__name__, exc)
    print(f"[acopfbench] run {name} FAILED: {type(exc).__name__}: {exc} (see {run_dir / 'error.txt'})",
          file=sys.stderr)
    if multirun and isinstance(exc, (Exception, SystemExit)):
        return None  # the sweep goes on (a SystemExit here would end it, with status 0)
    if isinstance(exc, SystemExit):  # outside the method's code (the method's is a MethodError)
        raise RuntimeError(f"run {name}: SystemExit({exc.code!r}) raised outside the method's code") from exc
    raise
