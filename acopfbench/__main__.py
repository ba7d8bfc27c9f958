"""Hydra entry point: ``acopfbench method=lagrangian case=118 local_frac=1.0`` (or ``python -m
acopfbench ...``).

Composes ``conf/config.yaml`` against the structured schema (a wrong key or value fails here,
before any solve), runs :func:`acopfbench.experiment.run` in the Hydra run directory, and tracks
the run in MLflow, its metrics sent as they are produced.  The run's story goes to Python logging
(Hydra's job log ``<run dir>/acopfbench.log`` and the console).

How a run ends:

* finished: FINISHED, with every artifact;
* an :class:`~acopfbench.errors.InputError` (bad case, setting, damaged cache): FAILED (traceback
  in ``error.txt``); a single run exits with status 2 and one line on stderr, in a multirun the
  sweep goes on;
* any other error: FAILED; a single run re-raises (Hydra prints it), a multirun goes on;
* SIGINT (Ctrl-C) or SIGTERM (a scheduler): KILLED, with what was finished kept in the run
  directory (``interrupted.txt`` says where it stopped) and logged as artifacts; the sweep's parent
  run too; exit status 130 or 143.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import logging  # noqa: E402

import hydra  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402

from .cli import CONFIG_PATH, EXIT_INPUT_ERROR, run_entry  # noqa: E402
from .config import register  # noqa: E402

register()
log = logging.getLogger("acopfbench")

# the keys a point of an experiment's ``grid`` sets, each given on the command line of its job
GRID_KEYS = ("case", "method", "local_frac")


def _method_yaml(name: str):
    """The method group's option ``name`` (``conf/method/<name>.yaml``, or its packaged copy)."""
    from pathlib import Path
    if CONFIG_PATH.startswith("pkg://"):
        from importlib.resources import files
        f = files(CONFIG_PATH[len("pkg://"):]).joinpath("method", f"{name}.yaml")
    else:
        f = Path(CONFIG_PATH) / "method" / f"{name}.yaml"
    if not f.is_file():
        return None
    return OmegaConf.create(f.read_text())


def _apply_grid_point(cfg: DictConfig) -> None:
    """Set ``cfg`` to point ``grid_point`` of its ``grid`` (case, method group option, local_frac):
    the config that the grid sweeper's job for that point composes to (``tests/test_config.py``
    compares the two)."""
    if cfg.get("grid_point") is None:
        return
    from .config import MethodConfig
    if not 0 <= int(cfg.grid_point) < len(cfg.grid):
        raise ValueError(f"grid_point={cfg.grid_point} is outside the grid (0..{len(cfg.grid) - 1})")
    point = dict(cfg.grid[int(cfg.grid_point)])
    name = point.pop("method")
    method = _method_yaml(name)
    if method is None:
        raise ValueError(f"grid point {cfg.grid_point}: no method config {name!r}")
    cfg.method = OmegaConf.merge(OmegaConf.structured(MethodConfig), method, point.pop("method_params", {}))
    for k, v in point.items():
        OmegaConf.update(cfg, k, v, merge=True)


def _check_grid_run(cfg: DictConfig, task_overrides: list[str], multirun: bool) -> None:
    """An experiment with a ``grid`` (``experiment=paper``) is a sweep: without ``-m`` only one of
    its jobs may run, named by its own values; ``grid_point`` no longer selects a job's settings
    (they would be hidden from Hydra's saved config)."""
    from .errors import ConfigError
    if cfg.get("grid_point") is not None:
        if 0 <= int(cfg.grid_point) < len(cfg.grid or []):
            from .sweeper import point_overrides
            hint = " ".join(point_overrides(dict(cfg.grid[int(cfg.grid_point)])))
            raise ConfigError(f"grid_point={cfg.grid_point} selects a job of the grid sweep (-m); for that job "
                              f"alone give its values: {hint}")
        raise ConfigError(f"grid_point={cfg.grid_point} is outside the grid (0..{len(cfg.grid or []) - 1})")
    if multirun or not cfg.get("grid"):
        return
    given = {o.split("=", 1)[0].lstrip("+~") for o in task_overrides}
    missing = [k for k in GRID_KEYS if k not in given]
    if missing:
        raise ConfigError(f"this experiment is a sweep of {len(cfg.grid)} jobs: run it with -m, or run one of its "
                          f"jobs by giving its {', '.join(missing)} (e.g. {' '.join(_first_point(cfg))})")


def _first_point(cfg) -> list[str]:
    from .sweeper import point_overrides
    return point_overrides(dict(cfg.grid[0]))


def _case_label(case: str) -> str:
    """The network's name for run names: a bundled alias as given, a path by its file name."""
    from pathlib import Path
    c = str(case)
    return Path(c).stem if c.endswith(".m") or "/" in c or os.sep in c else c


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="config")
def main(cfg: DictConfig):
    import json
    import signal
    import sys
    import time
    import traceback
    from pathlib import Path

    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    from .errors import InputError
    from .experiment import run
    from .progress import check_interrupt, metric_sink
    from .tracking import (Interrupted, Tracker, environment, flatten, install_signal_handlers, parent_run_id,
                           signal_received, standard_tags)

    install_signal_handlers()
    hc = HydraConfig.get()
    run_dir = Path(hc.runtime.output_dir)
    multirun = hc.mode == RunMode.MULTIRUN
    name = f"{_case_label(cfg.case)}-{cfg.method.name}-lf{float(cfg.local_frac):.2f}-s{cfg.seed}"
    log.info("run %s: case=%s method=%s local_frac=%s seed=%s; run directory %s", name, cfg.case, cfg.method.name,
             cfg.local_frac, cfg.seed, run_dir)
    tr = Tracker(cfg.tracking.enabled, cfg.tracking.uri, cfg.tracking.experiment, cfg.tracking.artifact_location)
    tr.start(run_name=name, tags={**standard_tags(cfg), "run_dir": str(run_dir), "acopfbench.kind": "job"},
             parent_id=parent_run_id())
    if tr.run_id:
        log.info("tracked in MLflow at %s: experiment %r, run %s", cfg.tracking.uri, cfg.tracking.experiment,
                 tr.run_id)
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    try:
        with metric_sink(tr.sink):
            _check_grid_run(cfg, list(hc.overrides.task), multirun)
            resolved = OmegaConf.to_container(cfg, resolve=True)
            tr.log_params({**{k: v for k, v in flatten(resolved).items() if not k.startswith("grid")},
                           **environment()})
            metrics = run(cfg, run_dir, progress=cfg.progress)
            check_interrupt()  # a signal swallowed by the last solve
    except BaseException as exc:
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
        if isinstance(exc, InputError):
            raise SystemExit(EXIT_INPUT_ERROR) from None  # the one line above says it all
        raise
    ctx = json.loads((run_dir / "context.json").read_text())
    tr.log_params({"method": cfg.method.name, "dataset_key": ctx["dataset_key"], "network_fingerprint": ctx["network_fingerprint"],
                   "package_version": ctx["package_version"], "n_samples": ctx["n_samples"],
                   "variation": ctx["variation"], "network": ctx["case"],
                   **{f"ipopt.{k}": v for k, v in ctx["ipopt_options"].items()}})
    tr.set_tag("network", ctx["case"])
    tr.log_metrics(metrics)
    tr.log_artifacts(run_dir)
    tr.end("FINISHED")
    log.info("run %s metrics: %s", name, ", ".join(f"{k}={v:.6g}" for k, v in sorted(metrics.items())
                                                   if isinstance(v, float)))
    keys = ("cost_ratio_mean", "global_rate", "convergence_rate", "speedup_vs_random_mean", "pf_cost_ratio_mean")
    shown = ", ".join(f"{k}={metrics[k]:.4g}" for k in keys if isinstance(metrics.get(k), float))
    print(f"[acopfbench] {name}: {shown}  ->  {run_dir}")
    return metrics.get("cost_ratio_mean")


def cli() -> None:
    """The ``acopfbench`` console script."""
    run_entry(main, "acopfbench")


if __name__ == "__main__":
    cli()
