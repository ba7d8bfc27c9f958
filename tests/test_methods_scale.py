"""Tests of acopfbench/learning/methods/regression_pd.py, acopfbench/data/state.py and acopfbench/reporting/scale_figure.py:
the primal-dual regression runs end to end through the harness on the 22-bus loop (reduced size)
and its start needs fewer IPOPT iterations than the flat start; the labels keep the full state."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_dir

from acopfbench.opf.acopf import ACOPF
from acopfbench.grid.cases import load_case
from acopfbench.app.schema import register
from acopfbench.data.state import dual_columns, stack_state
from acopfbench.core.errors import ConfigError, DatasetError, InputError
from acopfbench.bench.experiment import run
from acopfbench.reporting.scale_figure import fig_scale_time
from acopfbench.learning.methods import Context, get_method
from acopfbench.learning.methods.regression_pd import START_PRESETS, RidgePCA

from tests.conftest import shared_cache

register()

# one xdist worker for the whole file: its module fixtures are built once (tests/conftest.py)
pytestmark = pytest.mark.xdist_group("test_methods_scale")

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"


def make_cfg(cache_dir, *overrides):
    base = ["case=22", "data.n_samples=200", "data.certificate=false", "data.lagrangian_variants=[]",
            "tracking.enabled=false", f"data.cache_dir={cache_dir}", "parallel.n_jobs=1", "model.device=cpu",
            "progress=false", "solver.baselines=[flat,default]"]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=base + list(overrides))


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    """The session's dataset cache: the 22-bus dataset without certificate (the labels'
    key does not name the Lagrangian variants) is the one tests/test_methods.py uses."""
    return shared_cache(tmp_path_factory)


@pytest.fixture(scope="module")
def pd_run(cache_dir, tmp_path_factory):
    d = tmp_path_factory.mktemp("regression_pd")
    return run(make_cfg(cache_dir, "method=regression_pd"), d, progress=False), d


def test_regression_pd_start_helps(pd_run):
    m, d = pd_run
    assert m["n_test"] == 20 and m["n_train"] == 180
    assert m["convergence_rate"] == 1.0 and m["fallback_count"] == 0
    assert m["cost_ratio_max"] <= 1.0 + 1e-6
    assert m["flat_ipopt_iter_median"] == 9.0  # the 22-bus flat start (pinned in RESULTS_default_start.md)
    assert m["ipopt_iter_median"] <= 3.0
    assert m["iter_ratio_vs_flat_median"] >= 3.0
    inst = pd.read_parquet(d / "instances.parquet")
    assert set(inst["start_kind"]) == {"regression_pd"}
    assert m["train_n_outputs"] == 2 * 66 + ACOPF(load_case("22")).ng_constraints


@pytest.mark.slow  # 4 s: make test-slow, so that make test stays under 3 min
def test_regression_pd_primal_only_and_mlp(cache_dir, tmp_path_factory):
    m = run(make_cfg(cache_dir, "method=regression_pd", "method.dual=false"),
            tmp_path_factory.mktemp("rpd_primal"), progress=False)
    assert m["convergence_rate"] == 1.0 and m["train_n_outputs"] == 66
    assert m["ipopt_iter_median"] < m["flat_ipopt_iter_median"]
    m2 = run(make_cfg(cache_dir, "method=regression_pd", "method.regressor=mlp", "model.max_epochs=30"),
             tmp_path_factory.mktemp("rpd_mlp"), progress=False)
    assert m2["convergence_rate"] == 1.0 and np.isfinite(m2["train_val_loss"])


def test_labels_keep_the_full_state(cache_dir, pd_run):
    from acopfbench.bench.run_data import get_dataset
    net = load_case("22")
    _, ds = get_dataset(make_cfg(cache_dir, "method=regression_pd"), net, progress=False)
    nlp = ACOPF(net)
    ok = ds.solutions[ds.solutions.status == "ok"]
    y = stack_state(ok, nlp.nx, nlp.ng_constraints)
    assert y.shape == (len(ok), 2 * nlp.nx + nlp.ng_constraints)
    r = ok.iloc[0]
    np.testing.assert_allclose(r["x"], nlp.pack(r["va"], r["vm"], r["pg"], r["qg"]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(r["lam_g"][:net.n_bus], r["lam_p"], rtol=0, atol=1e-12)
    res = nlp.solve(start="flat")
    cols = dual_columns(res)
    assert cols["lam_x"].shape == (nlp.nx,) and cols["lam_g"].shape == (nlp.ng_constraints,)


def test_stack_state_refuses_old_or_wrong_labels():
    df = pd.DataFrame({"x": [np.zeros(3)], "lam_g": [np.zeros(2)]})
    with pytest.raises(DatasetError, match="lam_x"):
        stack_state(df, 3, 2)
    df["lam_x"] = [np.zeros(4)]
    with pytest.raises(DatasetError, match="'lam_x' has 4 entries, expected 3"):
        stack_state(df, 3, 2)
    assert issubclass(DatasetError, InputError)


def test_ridge_pca_recovers_a_linear_map():
    rng = np.random.default_rng(0)
    x = np.hstack([rng.normal(size=(80, 5)), np.ones((80, 1))])  # a constant column is dropped
    w = rng.normal(size=(5, 3))
    y = x[:, :5] @ w + np.array([1.0, -2.0, 0.5])
    m = RidgePCA(seed=0).fit(x, y)
    assert len(m.cols) == 5
    np.testing.assert_allclose(m.predict(x[:7]), y[:7], rtol=0, atol=1e-3)
    m1 = RidgePCA(n_components=1, alpha=1e-8).fit(x, y)  # one component cannot carry a rank-3 map
    assert np.max(np.abs(m1.predict(x) - y)) > 0.1


def test_bad_settings_name_the_key():
    net = load_case("22")
    ctx = Context(net=net, acopf=ACOPF(net))
    with pytest.raises(ConfigError, match="method.regressor='svm'"):
        get_method("regression_pd")({"regressor": "svm"}, ctx).fit(pd.DataFrame())
    with pytest.raises(ConfigError, match="method.start_options='fast'"):
        get_method("regression_pd")({"start_options": "fast"}, ctx).fit(pd.DataFrame())
    assert START_PRESETS["tuned"]["warm_start_init_point"] == "yes"


def test_fig_scale_time_writes_png_and_csv(tmp_path):
    rows = [{"network": n, "start": s, "sample": k, "time_s": 0.1 * (k + 1), "iterations": 3, "success": True}
            for n in ("a", "b") for s in ("flat", "learned", "oracle") for k in range(4)]
    paths = fig_scale_time(pd.DataFrame(rows), tmp_path)
    assert [p.name for p in paths] == ["fig_scale_time.png", "fig_scale_time.csv"]
    assert paths[0].stat().st_size > 1000
    assert len(pd.read_csv(paths[1])) == 24
    with pytest.raises(ValueError, match="time_s"):
        fig_scale_time(pd.DataFrame(rows).drop(columns="time_s"), tmp_path)


def test_oracle_label_is_the_speed_limit(cache_dir, tmp_path_factory, pd_run):
    """The stored label state as start: the primal-dual oracle needs at most the learned start's
    iterations (one or two on the 22-bus loop) and reaches the label's cost."""
    m = run(make_cfg(cache_dir, "method=oracle_label", "solver.baselines=[flat]"),
            tmp_path_factory.mktemp("oracle_label"), progress=False)
    assert m["convergence_rate"] == 1.0 and m["cost_ratio_max"] <= 1.0 + 1e-8
    assert m["ipopt_iter_median"] <= 2.0
    assert m["ipopt_iter_median"] <= pd_run[0]["ipopt_iter_median"]
    mp = run(make_cfg(cache_dir, "method=oracle_label", "method.dual=false", "solver.baselines=[flat]"),
             tmp_path_factory.mktemp("oracle_label_primal"), progress=False)
    assert mp["convergence_rate"] == 1.0
    assert m["ipopt_iter_median"] < mp["ipopt_iter_median"] < mp["flat_ipopt_iter_median"]
