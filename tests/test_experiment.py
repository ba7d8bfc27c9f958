"""Tests of acopfbench/bench/experiment.py's checks before any work: a run whose settings no dataset can
serve (``local_frac`` outside [0, 1], too few samples for a training and a test split, a shard size
below 1) is refused with a :class:`ConfigError` naming the key, before the case is solved or a
dataset folder is created."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from acopfbench.app.schema import register
from acopfbench.bench.settings import check_run_settings
from acopfbench.data.checks import min_samples
from acopfbench.core.errors import ConfigError, InputError

REPO = Path(__file__).resolve().parents[1]
register()


def compose_cfg(overrides=()):
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return compose("config", overrides=list(overrides))


@pytest.mark.parametrize("overrides, key", [
    (["local_frac=1.5"], "local_frac=1.5"),
    (["local_frac=-0.1"], "local_frac=-0.1"),
    (["data.shard_size=0"], "data.shard_size=0"),
    (["data.test_frac=0.0"], "data.test_frac=0.0"),
    (["data.test_frac=1.0"], "data.test_frac=1.0"),
])
def test_settings_no_run_can_serve_are_refused_by_key(overrides, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        check_run_settings(compose_cfg(overrides))


def test_unknown_baseline_is_refused_by_key():
    with pytest.raises(ConfigError) as e:
        check_run_settings(compose_cfg(["solver.baselines=[flat,ipopt]"]))
    assert "solver.baselines=['flat', 'ipopt']: 'ipopt' is no paired baseline" in str(e.value)
    assert "expected a list of flat, default, random" in str(e.value)


def test_default_accepted_as_baseline_and_default_baselines_unchanged():
    check_run_settings(compose_cfg(["solver.baselines=[flat,default,random]"]))
    assert list(compose_cfg().solver.baselines) == ["flat", "random"]
    assert compose_cfg(["method=default"]).method.name == "default"


@pytest.mark.parametrize("n, ok", [(0, False), (1, False), (5, False), (6, True), (400, True)])
def test_dataset_size_needs_a_training_and_a_test_load(n, ok):
    cfg = compose_cfg([f"data.n_samples={n}"])
    assert min_samples(0.1) == 6  # round(0.1 * 5) == 0 test loads; round(0.6) == 1
    if ok:
        check_run_settings(cfg, n)
    else:
        with pytest.raises(ConfigError, match=rf"data\.n_samples={n}.*>= 6"):
            check_run_settings(cfg, n)


def test_config_errors_are_input_errors():
    assert issubclass(ConfigError, InputError) and issubclass(InputError, ValueError)


@pytest.mark.parametrize("override, key", [
    ("local_frac=1.5", "local_frac"),
    pytest.param("data.n_samples=0", "data.n_samples", marks=pytest.mark.slow),  # 2.1 s each: make test-slow
    pytest.param("data.shard_size=0", "data.shard_size", marks=pytest.mark.slow)])
def test_cli_refuses_before_any_work(tmp_path, override, key):
    """``case=118`` on an empty cache: refused at once (no dataset folder is created, nothing solved),
    exit 2 with the key named on one line of stderr."""
    cache = tmp_path / "cache"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HYDRA_FULL_ERROR": "0"}
    p = subprocess.run([sys.executable, "-m", "acopfbench", "method=flat", "case=118", override,
                        "tracking.enabled=false", f"data.cache_dir={cache}", f"hydra.run.dir={tmp_path / 'run'}"],
                       capture_output=True, text=True, timeout=120, cwd=REPO, env=env)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0], p.stderr
    assert not cache.exists() or not any(cache.iterdir())
