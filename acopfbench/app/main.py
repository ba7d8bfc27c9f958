"""Hydra entry point: ``acopfbench method=lagrangian case=118 local_frac=1.0`` (or ``python -m
acopfbench ...``).

Composes ``conf/config.yaml`` against the structured schema (a wrong key or value fails here,
before any solve; every key and value is then checked, :mod:`acopfbench.app.settings`: a single
run refuses a bad one before anything is tracked or loaded, a sweep's job ends FAILED), runs :func:`acopfbench.bench.experiment.run_job` in the Hydra run directory, and tracks
the run in MLflow (:func:`acopfbench.bench.tracked_job.tracked_run`: how a run ends, FINISHED, FAILED or KILLED),
its metrics sent as they are produced.  The run's story goes to Python logging (Hydra's job log
``<run dir>/acopfbench.log`` and the console).
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from acopfbench.app.cli import CONFIG_PATH, EXIT_INPUT_ERROR, job_started, one_line, run_entry
from acopfbench.app.schema import RunConfig, register
from acopfbench.core.errors import InputError
from acopfbench.core.threads import one_thread_per_process

register()

# the keys a point of an experiment's ``grid`` sets, each given on the command line of its job
GRID_KEYS = ("case", "method", "local_frac")


def _check_grid_run(cfg: DictConfig, task_overrides: list[str], multirun: bool) -> None:
    """An experiment with a ``grid`` (``experiment=paper``) is a sweep: without ``-m`` only one of
    its jobs may run, named by its own values; ``grid_point`` is refused (a job's settings set by it
    would be hidden from Hydra's saved config)."""
    from acopfbench.core.errors import ConfigError
    if cfg.get("grid_point") is not None:
        if 0 <= int(cfg.grid_point) < len(cfg.grid or []):
            from acopfbench.tracking.grid_sweeper import point_overrides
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


def _adopt_source(cfg: DictConfig, task_overrides: list[str]) -> None:
    """With ``data.source``: the run's ``case``, ``modify`` and data settings are the folder's, those
    given on the command line refused where they disagree (:func:`acopfbench.bench.run_data.adopt_source`)."""
    if cfg.data.get("source") or cfg.data.get("source_sha256"):
        from acopfbench.bench.run_data import adopt_source
        adopt_source(cfg, [o.split("=", 1)[0] for o in task_overrides])


def _first_point(cfg) -> list[str]:
    from acopfbench.tracking.grid_sweeper import point_overrides
    return point_overrides(dict(cfg.grid[0]))


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="config")
def main(cfg: DictConfig):
    """Compose (Hydra), run (:func:`acopfbench.bench.experiment.run_job`), track (:func:`acopfbench.bench.tracked_job.tracked_run`)."""
    one_thread_per_process()  # before casadi, numpy or torch is loaded (also in a launcher's worker)
    import sys
    from pathlib import Path

    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    from acopfbench.app.settings import check_run_config
    from acopfbench.bench.settings import check_method_topology

    job_started()
    hc = HydraConfig.get()
    run_dir = Path(hc.runtime.output_dir)
    multirun = hc.mode == RunMode.MULTIRUN

    def check() -> None:  # every key and value, before the network is read or a dataset built
        check_run_config(cfg)
        check_method_topology(cfg)  # a method that cannot run on the dataset's topology (data/topology=n-1)
        _check_grid_run(cfg, list(hc.overrides.task), multirun)
        _adopt_source(cfg, list(hc.overrides.task))

    if not multirun:  # a single run: refused before MLflow, torch or the network is loaded
        try:
            check()
        except InputError as exc:
            print(f"acopfbench: error: {one_line(exc)}", file=sys.stderr)
            raise SystemExit(EXIT_INPUT_ERROR) from None  # Hydra adds nothing to a SystemExit
    else:  # the job's name and params come from the folder; a refusal is raised again by check() in the run
        try:
            _adopt_source(cfg, list(hc.overrides.task))
        except InputError:
            pass
    from acopfbench.bench.experiment import run_job
    from acopfbench.bench.tracked_job import tracked_run
    try:
        metrics = tracked_run(cfg, run_dir, multirun, work=lambda: run_job(cfg, run_dir, progress=cfg.progress),
                              check=check, overrides=list(hc.overrides.task))
    except InputError:
        raise SystemExit(EXIT_INPUT_ERROR) from None  # tracked_run printed the one line

    return None if metrics is None else metrics.get("cost_ratio_mean")


def cli() -> None:
    """The ``acopfbench`` console script: a ``method=`` override naming no known method (built in
    or from an installed plugin) ends it with status 2 and the list of known methods, before Hydra
    composes anything; a multirun with a job that did not finish exits with status 1 after its
    summary (:data:`EXIT_SWEEP_FAILED`)."""
    one_thread_per_process()  # before casadi, numpy or torch is loaded (acopfbench.core.threads)
    import sys

    from acopfbench.app.method_check import check_method_overrides
    from acopfbench.tracking.sweep_parent import last_sweep
    run_entry(lambda: check_method_overrides(sys.argv[1:]), "acopfbench")
    run_entry(main, "acopfbench", RunConfig)
    outcome = last_sweep()
    if outcome is not None and outcome.unfinished:
        print(f"acopfbench: {outcome.describe()}", file=sys.stderr)
        raise SystemExit(EXIT_SWEEP_FAILED)


#: The exit status of a multirun in which some job failed or was killed.
EXIT_SWEEP_FAILED = 1


if __name__ == "__main__":
    cli()
