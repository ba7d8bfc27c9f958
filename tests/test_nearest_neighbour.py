"""Tests of acopfbench/learning/methods/nearest.py: the nearest training label as the start, its
lookup against a brute-force one, and a run end to end on the 22-bus loop at reduced size."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from acopfbench.app.schema import register
from acopfbench.bench.experiment import run
from acopfbench.learning.methods.nearest import nearest_rows

from tests.conftest import shared_cache

register()

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"


def test_nearest_rows_is_the_brute_force_argmin():
    rng = np.random.default_rng(0)
    a, b = rng.standard_normal((300, 7)), rng.standard_normal((41, 7))
    want = np.argmin(((b[:, None, :] - a[None, :, :]) ** 2).sum(-1), axis=1)
    np.testing.assert_array_equal(nearest_rows(a, b, block=16), want)
    np.testing.assert_array_equal(nearest_rows(a, a[[5, 9, 200]]), [5, 9, 200])  # a training load finds itself


@pytest.mark.slow  # a 60-load 22-bus dataset and run: about 20 s
def test_it_runs_and_starts_at_a_training_label(tmp_path_factory):
    """On the 22-bus loop with global labels the nearest label is a near-optimal state: every test
    load converges to the global optimum, in fewer IPOPT iterations than the flat start."""
    cache = shared_cache(tmp_path_factory)
    base = ["case=22", "method=nearest_neighbour", "data.n_samples=60", "data.certificate=false",
            "tracking.enabled=false", f"data.cache_dir={cache}", "parallel.n_jobs=1", "progress=false",
            "solver.baselines=[flat]"]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=base)
    m = run(cfg, tmp_path_factory.mktemp("nearest"), progress=False)
    assert m["n_test"] == 6 and m["convergence_rate"] == 1.0 and m["global_rate"] == 1.0
    assert math.isfinite(m["inference_time_s"]) and m["cost_ratio_mean"] >= 1.0 - 1e-6
    assert m["ipopt_iter_median"] < m["flat_ipopt_iter_median"]
