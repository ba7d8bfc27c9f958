"""Tests of acopfbench/app/schema.py and the Hydra configuration in conf/: the real primary config is
composed against the structured schema, and a wrong key, type or group option fails at
composition (in the API and through the CLI), before any dataset is built or any solve is run."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

from acopfbench.app.schema import register
from acopfbench.learning.methods import METHODS

REPO = Path(__file__).resolve().parents[1]
CONF_DIR = REPO / "conf"
_MISSING = object()

register()


def compose_cfg(overrides=()):
    """The primary config ``conf/config.yaml`` with ``overrides`` (no hydra node)."""
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=list(overrides))


# ------------------------------------------------------------------------------------------------
# composition
# ------------------------------------------------------------------------------------------------

def test_primary_config_has_the_documented_keys():
    cfg = compose_cfg()
    for key in ("case", "method", "local_frac", "seed", "data.n_samples", "tracking.enabled"):
        assert OmegaConf.select(cfg, key, default=_MISSING) is not _MISSING, key
    assert cfg.case == "22"
    assert cfg.method.name == "lagrangian" and cfg.method.variant == "faithful"
    assert cfg.local_frac == 0.0 and isinstance(cfg.local_frac, float)
    assert cfg.seed == 0
    assert cfg.data.n_samples is None  # the case's default (case_defaults) applies
    assert cfg.tracking.enabled is True
    assert cfg.tracking.uri.startswith("sqlite:///")
    assert set(cfg.case_defaults) == {"case22loop", "case118mod", "case39"}


@pytest.mark.parametrize("value, expected", [("118", "118"), ("22", "22"), ("39", "39"),
                                             ("case22loop", "case22loop")])
def test_integer_looking_case_composes_as_a_string(value, expected):
    cfg = compose_cfg([f"case={value}"])
    assert cfg.case == expected
    assert isinstance(cfg.case, str)


def test_case_118_resolves_to_the_bundled_network():
    from acopfbench.grid.cases import load_case
    net = load_case(compose_cfg(["case=118"]).case)
    assert net.name == "case118mod" and net.n_bus == 118


@pytest.mark.parametrize("method_file", sorted((CONF_DIR / "method").glob("*.yaml")), ids=lambda p: p.stem)
def test_every_method_config_selects_its_method(method_file):
    cfg = compose_cfg([f"method={method_file.stem}"])
    assert cfg.method.name == method_file.stem
    assert cfg.method.name in METHODS


def test_every_registered_method_has_a_config():
    assert {p.stem for p in (CONF_DIR / "method").glob("*.yaml")} == set(METHODS)


def test_baker2020_selected_with_overrides():
    cfg = compose_cfg(["method=baker2020", "local_frac=0.75", "seed=3", "data.n_samples=40",
                       "tracking.enabled=false"])
    assert cfg.method.name == "baker2020"
    assert "variant" not in cfg.method  # the lagrangian file's variant does not leak in
    assert (cfg.local_frac, cfg.seed, cfg.data.n_samples, cfg.tracking.enabled) == (0.75, 3, 40, False)


def _message(exc: BaseException) -> str:
    """The exception's text together with its causes (Hydra chains the OmegaConf error)."""
    parts = []
    while exc is not None:
        parts.append(str(exc))
        exc = exc.__cause__ or exc.__context__
    return "\n".join(parts)


def test_typo_key_fails_naming_the_key():
    with pytest.raises(ConfigCompositionException) as ei:
        compose_cfg(["data.n_sample=3"])
    assert "data.n_sample" in _message(ei.value)


@pytest.mark.parametrize("override, words", [
    ("local_frac=abc", ("local_frac", "abc")),
    ("seed=1.5", ("seed", "1.5")),
    ("data.n_samples=many", ("n_samples", "many")),
    ("tracking.enabled=maybe", ("enabled", "maybe")),
])
def test_wrong_type_fails_naming_key_and_value(override, words):
    with pytest.raises(ConfigCompositionException) as ei:
        compose_cfg([override])
    msg = _message(ei.value)
    for w in words:
        assert w in msg


def test_unknown_method_fails_listing_the_valid_ones():
    with pytest.raises(ConfigCompositionException) as ei:
        compose_cfg(["method=nope"])
    msg = _message(ei.value)
    assert "method/nope" in msg
    for name in ("lagrangian", "baker2020", "oracle"):
        assert name in msg


def test_typo_inside_a_method_group_fails():
    with pytest.raises(ConfigCompositionException) as ei:
        compose_cfg(["method.varient=box"])
    assert "method.varient" in _message(ei.value)


def test_ci_experiment_holds_only_its_differences():
    cfg = compose_cfg(["experiment=ci", "local_frac=0.5"])
    assert (cfg.case, cfg.data.n_samples, cfg.data.certificate, cfg.model.max_epochs) == ("22", 300, False, 200)
    assert list(cfg.data.lagrangian_variants) == ["faithful"]
    assert cfg.local_frac == 0.5  # a command-line override still wins over the experiment
    assert cfg.model.hidden == [256, 256]  # untouched groups keep their defaults


def test_paper_experiment_grid_points():
    from tests.gridpoint import _apply_grid_point
    from acopfbench.grid.cases import load_case
    cfg = compose_cfg(["experiment=paper"])
    assert len(cfg.grid) == 20
    for point in cfg.grid:
        assert point.method in METHODS
        load_case(point.case)  # every case resolves
    cfg = compose_cfg(["experiment=paper", "grid_point=12"])
    _apply_grid_point(cfg)
    assert (cfg.case, cfg.method.name, cfg.local_frac) == ("118", "lagrangian", 1.0)
    assert cfg.method.variant == "faithful"
    cfg = compose_cfg(["experiment=paper", "grid_point=15"])
    _apply_grid_point(cfg)
    assert (cfg.case, cfg.method.name, cfg.local_frac) == ("118", "baker2020", 1.0)
    assert "variant" not in cfg.method
    with pytest.raises(ValueError, match="outside the grid"):
        _apply_grid_point(compose_cfg(["experiment=paper", "grid_point=20"]))


def test_unknown_experiment_fails():
    """``experiment=<typo>`` must fail like ``method=<typo>``; with ``optional experiment`` in the
    defaults list Hydra silently skips a missing experiment file and runs the default config."""
    with pytest.raises(ConfigCompositionException) as ei:
        compose_cfg(["experiment=no_such_experiment"])
    assert "no_such_experiment" in _message(ei.value)


# ------------------------------------------------------------------------------------------------
# the CLI
# ------------------------------------------------------------------------------------------------

def _cli(tmp: Path, *overrides: str, env: dict | None = None, timeout: float = 120):
    cmd = [sys.executable, "-m", "acopfbench", *overrides, f"hydra.run.dir={tmp}/run",
           f"data.cache_dir={tmp}/datasets", f"tracking.uri=sqlite:///{tmp}/mlflow.db"]
    full_env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO), **(env or {})}
    return subprocess.run(cmd, cwd=tmp, env=full_env, capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("override, words", [
    ("data.n_sample=3", ("data.n_sample",)),
    ("local_frac=abc", ("local_frac", "abc")),
    ("method=nope", ("unknown method 'nope'", "known methods: baker2020")),  # refused before Hydra composes
])
def test_cli_bad_override_exits_before_any_solve(tmp_path, override, words):
    out = _cli(tmp_path, override)
    assert out.returncode != 0
    for w in words:
        assert w in out.stderr
    assert "Traceback" not in out.stderr  # Hydra's short error, not a crash
    # nothing ran: no run directory, no dataset cache, no tracking store, nothing under cwd
    assert not (tmp_path / "run").exists()
    assert not (tmp_path / "datasets").exists()
    assert not (tmp_path / "mlflow.db").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_the_wide_experiment_composes_its_points():
    """``experiment=wide`` (issue 29): glocal by default, every method of the suite, local_frac 0,
    0.5 and 1 where a strictly local optimum exists; its profile points select the profile sampler at
    the network's loadability, its 1354-bus points the flat-start discovery."""
    from acopfbench.tracking.grid_sweeper import point_overrides
    cfg = compose_cfg(["experiment=wide"])
    assert cfg.data.sampler.name == "glocal" and cfg.data.sampler.l == 0.8 and cfg.data.sampler.u == 1.2
    grid = OmegaConf.to_container(cfg.grid, resolve=False)
    methods = {p["method"] for p in grid}
    assert {"flat", "default", "oracle", "nearest_neighbour", "label_free", "regression", "baker2020",
            "lagrangian", "lagrangian_relabel"} <= methods
    assert {p["local_frac"] for p in grid if p["case"] == "39"} == {0.0}
    prof = next(p for p in grid if p.get("data/sampler") == "profile")
    big = next(p for p in grid if "1354" in p["case"])
    c = compose_cfg(["experiment=wide"] + point_overrides(prof))
    assert c.method.name == prof["method"] and c.data.sampler.u == "max_feasible"
    c = compose_cfg(["experiment=wide"] + point_overrides(big))
    assert c.method.name == big["method"] and c.data.discovery.n_gaussian == 0
