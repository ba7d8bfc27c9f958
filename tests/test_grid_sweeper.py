"""Tests of acopfbench/tracking/grid_sweeper.py: ``experiment=paper`` composed as a Hydra sweep whose every job
carries, in its saved ``.hydra/config.yaml`` and ``overrides.yaml``, the case, method and
local_frac that it runs.  The sweep goes through Hydra's own multirun machinery (the grid sweeper,
the basic launcher, the job's saved configs) with a task that runs nothing."""

from __future__ import annotations

import logging

from pathlib import Path

import pytest
from hydra import initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

from acopfbench.app.schema import register
from acopfbench.tracking.grid_sweeper import point_overrides, select_points

REPO = Path(__file__).resolve().parents[1]
CONF_DIR = REPO / "conf"

register()

# the paper's grid (section V), written out here independently of conf/experiment/paper.yaml
PAPER_GRID = ({("22", m, lf) for m in ("lagrangian", "baker2020") for lf in (0.0, 0.25, 0.5, 0.75, 1.0)}
              | {("118", m, lf) for m in ("lagrangian", "baker2020") for lf in (0.5, 0.75, 1.0)}
              | {("39", m, 0.0) for m in ("lagrangian", "lagrangian_relabel", "random", "flat")})


def compose_sweep(tmp_path: Path, overrides: list[str], callback: bool = False) -> list[Path]:
    """Run the multirun ``overrides`` through Hydra with a task that does nothing; the job dirs.
    ``callback``: with acopfbench's sweep callback (tracking off), which writes the sweep's plan
    and summary."""
    seen = []

    def task(cfg):
        seen.append(cfg)

    sweep = tmp_path / "sweep"
    # Hydra's `disabled` logging configs disable every existing logger (logging.config.dictConfig):
    # restore them, or later tests that read the package's log records (caplog) see none
    root = logging.getLogger()
    saved = (root.level, list(root.handlers),
             {n: lg.disabled for n, lg in logging.root.manager.loggerDict.items() if isinstance(lg, logging.Logger)})
    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
            GlobalHydra.instance().hydra.multirun(
                config_name="config", task_function=task,
                overrides=[*overrides, f"hydra.sweep.dir={sweep}",
                           *(["tracking.enabled=false"] if callback else ["~hydra.callbacks.sweep_tracking"]),
                           "hydra/job_logging=disabled", "hydra/hydra_logging=disabled"])
    finally:
        root.setLevel(saved[0])
        root.handlers[:] = saved[1]
        for name, lg in logging.root.manager.loggerDict.items():
            if isinstance(lg, logging.Logger):
                lg.disabled = saved[2].get(name, False)
    jobs = sorted((d for d in sweep.iterdir() if d.is_dir()), key=lambda d: int(d.name))
    assert len(jobs) == len(seen)
    return jobs


@pytest.mark.slow  # 20 Hydra jobs (about 16 CPU-seconds); the 6 of case=118 below stay in the fast suite
def test_every_paper_job_saves_the_settings_it_runs(tmp_path):
    jobs = compose_sweep(tmp_path, ["experiment=paper"])
    assert len(jobs) == 20
    ran = set()
    for job in jobs:
        cfg = OmegaConf.load(job / ".hydra" / "config.yaml")
        overrides = list(OmegaConf.load(job / ".hydra" / "overrides.yaml"))
        point = (cfg.case, cfg.method.name, cfg.local_frac)
        ran.add(point)
        # the overrides name the job's own values, and Hydra composed them into its config
        assert f"case={cfg.case}" in overrides and f"method={cfg.method.name}" in overrides
        assert f"local_frac={cfg.local_frac}" in overrides
        assert isinstance(cfg.case, str) and isinstance(cfg.local_frac, float)
        assert cfg.get("grid_point") is None
        # the method group switched, not only its name
        assert cfg.method.get("variant") == ("faithful" if cfg.method.name in ("lagrangian", "lagrangian_relabel")
                                             else None)
        # and the paper's per-case size applies (data.n_samples null: case_defaults)
        assert cfg.data.n_samples is None
    assert ran == PAPER_GRID


@pytest.mark.slow  # an end-to-end run of 6-17 s: in make test-slow, so that make test stays under 3 min
def test_paper_jobs_match_the_grid_points_in_process(tmp_path):
    """Each job's saved config equals the in-process application of its grid point."""
    from hydra import compose

    from tests.gridpoint import _apply_grid_point
    jobs = compose_sweep(tmp_path, ["experiment=paper", "case=118"])
    assert len(jobs) == 6
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        grid = compose("config", overrides=["experiment=paper"]).grid
        for job in jobs:
            saved = OmegaConf.load(job / ".hydra" / "config.yaml")
            k = next(i for i, p in enumerate(grid) if (p.case, p.method, p.local_frac)
                     == (saved.case, saved.method.name, saved.local_frac))
            applied = compose("config", overrides=["experiment=paper", f"grid_point={k}"])
            _apply_grid_point(applied)
            applied.grid_point = None
            assert OmegaConf.to_container(applied.method) == OmegaConf.to_container(saved.method)
            assert (applied.case, applied.local_frac) == (saved.case, saved.local_frac)


@pytest.mark.slow  # 4 s: make test-slow, so that make test stays under 3 min
def test_grid_keys_select_points_and_other_sweeps_cross_them(tmp_path):
    jobs = compose_sweep(tmp_path, ["experiment=paper", "case=22", "method=lagrangian", "local_frac=0.0,1.0",
                                    "seed=0,1", "data.n_samples=100"])
    got = sorted((OmegaConf.load(j / ".hydra" / "config.yaml").local_frac,
                  OmegaConf.load(j / ".hydra" / "config.yaml").seed) for j in jobs)
    assert got == [(0.0, 0), (0.0, 1), (1.0, 0), (1.0, 1)]
    for j in jobs:
        cfg = OmegaConf.load(j / ".hydra" / "config.yaml")
        assert (cfg.case, cfg.method.name, cfg.data.n_samples) == ("22", "lagrangian", 100)


def test_grid_point_selects_by_index(tmp_path):
    jobs = compose_sweep(tmp_path, ["experiment=paper", "grid_point=10,15"])
    got = [(c.case, c.method.name, c.local_frac) for c in (OmegaConf.load(j / ".hydra" / "config.yaml")
                                                          for j in jobs)]
    assert got == [("118", "lagrangian", 0.5), ("118", "baker2020", 1.0)]


@pytest.mark.slow  # an end-to-end run of 6-17 s: in make test-slow, so that make test stays under 3 min
def test_a_sweep_without_grid_is_the_basic_sweep(tmp_path):
    jobs = compose_sweep(tmp_path, ["method=lagrangian,baker2020", "local_frac=0.0,1.0"])
    got = {(c.method.name, c.local_frac) for c in (OmegaConf.load(j / ".hydra" / "config.yaml") for j in jobs)}
    assert got == {(m, lf) for m in ("lagrangian", "baker2020") for lf in (0.0, 1.0)}


def test_no_matching_point_is_a_config_error(tmp_path):
    from acopfbench.core.errors import ConfigError
    with pytest.raises(ConfigError, match="no point of the grid matches case=57"):
        compose_sweep(tmp_path, ["experiment=paper", "case=57"])


def test_point_overrides_and_selection():
    grid = [{"case": "22", "method": "lagrangian", "local_frac": 0.0},
            {"case": "118", "method": "baker2020", "local_frac": 0.75}]
    assert point_overrides(grid[1]) == ["case=118", "method=baker2020", "local_frac=0.75"]
    assert [i for i, _ in select_points(grid, {"local_frac": ["0.75"]})] == [1]
    assert [i for i, _ in select_points(grid, {"case": ["22", "118"], "grid_point": ["0"]})] == [0]


@pytest.mark.slow  # 2-3 s each: in make test-slow (make test under 3 minutes on a 2.0 GHz machine)
@pytest.mark.parametrize("overrides", [["experiment=paper", "grid_point=10", "seed=0,1"],
                                       ["method=flat,random", "data.n_samples=40"]],
                         ids=["grid", "basic"])
def test_the_sweeps_plan_is_the_jobs_hydra_launches(tmp_path, overrides):
    """The plan written as the sweep starts (acopfbench/tracking/sweep_jobs.py, the jobs that the
    summary lists NOT_STARTED until they run) holds every job's overrides as Hydra's launcher gets
    them, in order, for the grid sweeper and for the basic sweeper."""
    import json

    from acopfbench.tracking.sweep_jobs import PLAN_FILE
    jobs = compose_sweep(tmp_path, overrides, callback=True)
    plan = json.loads((tmp_path / "sweep" / PLAN_FILE).read_text())["jobs"]
    assert len(plan) == len(jobs) == 2
    for job, planned in zip(jobs, plan):
        cfg = OmegaConf.load(job / ".hydra" / "config.yaml")
        assert planned["overrides"] == list(OmegaConf.load(job / ".hydra" / "overrides.yaml"))
        assert (planned["case"], planned["method"], planned["seed"]) == (cfg.case, cfg.method.name, cfg.seed)
        assert planned["local_frac"] == cfg.local_frac
