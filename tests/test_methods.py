"""Tests of acopfbench/learning/methods/, run end to end through acopfbench.bench.experiment.run (and so through
acopfbench/bench/harness.py and acopfbench/bench/metrics.py) on the 22-bus loop at reduced size.

The 22-bus loop has two solution branches; its strictly local solution costs about 30 % more than
the global one.  With every training label local (local_frac=1) the paper's claim is that
Algorithm 1 still reaches the global optimum, while a direct regression and Baker 2020 follow
their labels to the local cost (the contrast that makes the first claim falsifiable)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_dir

from acopfbench.learning import methods as methods_pkg
from acopfbench.opf.start import Start, flat_start
from acopfbench.grid.cases import UnknownCaseError, load_case
from acopfbench.app.schema import register
from acopfbench.bench.experiment import run
from acopfbench.learning.methods import Method, Prediction, UnknownMethodError, get_method
from acopfbench.learning.models import MLPRegressor

from tests.conftest import shared_cache

register()

# one xdist worker for the whole file: its module fixtures are built once (tests/conftest.py)
pytestmark = pytest.mark.xdist_group("test_methods")

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"

REQUIRED = ("cost_ratio_mean", "cost_ratio_max", "global_rate", "convergence_rate", "ipopt_iter_median",
            "ipopt_time_median_s", "ipopt_time_mean_s", "speedup_vs_random_mean", "speedup_vs_flat_median",
            "iter_ratio_vs_flat_median", "inference_time_s")
BAKER_EXTRA = ("pf_cost_ratio_mean", "max_violation")


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory):
    """The session's dataset cache (tests/conftest.py, shared with the other test files and xdist
    workers): the 22-bus dataset is labelled once (its key does not depend on the size, so every
    size below reuses the same shards)."""
    return shared_cache(tmp_path_factory)


def make_cfg(cache_dir, *overrides, n_samples=200, epochs=60):
    base = ["case=22", f"data.n_samples={n_samples}", "data.certificate=false", "tracking.enabled=false",
            f"model.max_epochs={epochs}", f"data.cache_dir={cache_dir}", "parallel.n_jobs=1",
            "model.device=cpu", "progress=false"]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=base + list(overrides))


def run_in(tmp_path_factory, name, cfg):
    run_dir = tmp_path_factory.mktemp(name)
    return run(cfg, run_dir, progress=False), run_dir


@pytest.fixture(scope="module")
def lagrangian_lf1(cache_dir, tmp_path_factory):
    return run_in(tmp_path_factory, "lagrangian_lf1", make_cfg(cache_dir, "method=lagrangian", "local_frac=1.0"))


@pytest.fixture(scope="module")
def baker_lf1(cache_dir, tmp_path_factory):
    return run_in(tmp_path_factory, "baker_lf1", make_cfg(cache_dir, "method=baker2020", "local_frac=1.0"))


@pytest.fixture(scope="module")
def baker_lf0(cache_dir, tmp_path_factory):
    # the sigmoid network needs its full default training (400 epochs, early stopping) to get
    # within 1 %: at 60 epochs its predicted cost is still ~8 % low
    return run_in(tmp_path_factory, "baker_lf0",
                  make_cfg(cache_dir, "method=baker2020", "local_frac=0.0", epochs=400))


# ------------------------------------------------------------------------------------------------
# the paper's 22-bus claims
# ------------------------------------------------------------------------------------------------

def test_lagrangian_reaches_global_from_local_labels(lagrangian_lf1):
    m, _ = lagrangian_lf1
    assert m["n_train"] == 180 and m["n_local_train"] == 180  # every training label strictly local
    assert m["dataset_branches"] == 2
    assert m["convergence_rate"] == 1.0
    assert m["cost_ratio_mean"] <= 1.001
    assert m["global_rate"] >= 0.95
    assert m["fallback_count"] == 0


def test_regression_follows_local_labels(cache_dir, tmp_path_factory):
    """The contrast: the same local labels, regressed directly, lead IPOPT to the local optimum."""
    m, _ = run_in(tmp_path_factory, "regression_lf1",
                  make_cfg(cache_dir, "method=regression", "local_frac=1.0"))
    assert m["convergence_rate"] == 1.0
    assert m["cost_ratio_mean"] >= 1.2
    assert m["global_rate"] <= 0.05


def test_baker_with_local_labels_is_far_above_global(baker_lf1):
    m, _ = baker_lf1
    assert m["cost_ratio_mean"] >= 1.2
    assert math.isfinite(m["pf_cost_ratio_mean"]) and m["pf_cost_ratio_mean"] > 0.9
    assert math.isfinite(m["max_violation"]) and m["max_violation"] >= 0.0
    assert m["global_rate"] == 0.0


def test_baker_with_global_labels_within_one_percent(baker_lf0):
    m, _ = baker_lf0
    assert abs(m["cost_ratio_mean"] - 1.0) <= 0.01
    assert abs(m["pf_cost_ratio_mean"] - 1.0) <= 0.01
    assert m["convergence_rate"] == 1.0


# ------------------------------------------------------------------------------------------------
# what a run writes
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("which, extra", [("lagrangian_lf1", ()), ("baker_lf1", BAKER_EXTRA)])
def test_metrics_json_has_the_required_keys(request, which, extra):
    m, run_dir = request.getfixturevalue(which)
    on_disk = json.loads((run_dir / "metrics.json").read_text())
    for k in REQUIRED + extra + ("fallback_count", "n_test", "train_time_s", "run_time_s"):
        assert k in on_disk, k
        assert k in m, k
    for k, v in m.items():  # the file is the returned dict, NaN written as null
        if isinstance(v, float) and not math.isfinite(v):
            assert on_disk[k] is None, k
        else:
            assert on_disk[k] == pytest.approx(v), k
    if which.startswith("lagrangian"):
        for k in REQUIRED:
            assert math.isfinite(m[k]), k
    ctx = json.loads((run_dir / "context.json").read_text())
    assert ctx["case"] == "case22loop" and ctx["n_samples"] == 200
    assert ctx["ipopt_options"]["tol"] == 1e-8


@pytest.mark.parametrize("which", ["lagrangian_lf1", "baker_lf1"])
def test_instances_one_row_per_test_load(request, which):
    m, run_dir = request.getfixturevalue(which)
    df = pd.read_parquet(run_dir / "instances.parquet")
    ctx = json.loads((run_dir / "context.json").read_text())
    assert len(df) == m["n_test"] == ctx["training_set"]["n_test"] == 20
    assert df["sample"].is_unique
    assert list(df["instance"]) == list(range(len(df)))
    assert np.all(np.isfinite(df["f_global"]))
    assert (run_dir / "weights.pt").exists() and (run_dir / "curves.csv").exists()


# ------------------------------------------------------------------------------------------------
# the harness: NaN predictions, failed solves
# ------------------------------------------------------------------------------------------------

def test_nan_prediction_falls_back_to_flat_and_is_counted(cache_dir, tmp_path_factory, monkeypatch):
    def nan_predict(self, x):
        return np.full((len(np.atleast_2d(x)), self.net[-1].out_features), np.nan)

    def nan_predict_tensor(self, x):
        import torch
        return torch.full((x.shape[0], self.net[-1].out_features), float("nan"))

    cfg = make_cfg(cache_dir, "method=lagrangian", "local_frac=0.0", epochs=3)
    monkeypatch.setattr(MLPRegressor, "predict", nan_predict)
    monkeypatch.setattr(MLPRegressor, "predict_tensor", nan_predict_tensor)  # Algorithm 1's path
    m, run_dir = run_in(tmp_path_factory, "nan_lagrangian", cfg)
    df = pd.read_parquet(run_dir / "instances.parquet")
    assert m["fallback_count"] == len(df) == 20
    assert df["fallback"].all()
    assert (df["start_kind"] == "flat").all()
    assert m["convergence_rate"] == 1.0  # the flat fallback still solves
    assert (df["iterations"] == df["flat_iterations"]).all()  # ... exactly as the flat baseline


class _HalfNaN(Method):
    """Every other test load gets a start whose x0 holds NaN (a Start object, not None)."""

    name = "half_nan"

    def predict(self, test):
        nlp = self.ctx.acopf
        starts = []
        for i in range(len(test)):
            st = flat_start(nlp)
            if i % 2 == 0:
                x0 = np.array(st.x0, float)
                x0[0] = np.nan
                st = Start("half_nan", x0)
            starts.append(st)
        return Prediction(starts=starts, inference_time_s=0.0)


def _register(monkeypatch, name, cls):
    """Register a test method in this process, as a built-in method is found: its class in the
    registry (``METHODS.classes``, where the classes found in the package's modules are kept); its
    configuration is the default ``method`` group (lagrangian's) with ``method.name`` overridden, so
    its class declares that group's parameter (``variant``), as a built-in method declares its own."""
    monkeypatch.setattr(cls, "param_defaults", {"variant": "faithful"})
    monkeypatch.setitem(methods_pkg.METHODS.classes, name, cls)


def test_start_holding_nan_fails_the_run_before_any_solve(cache_dir, tmp_path_factory, monkeypatch):
    """A Start holding NaN breaks the method contract (docs/METHOD_CONTRACT.md): the run fails,
    naming the method and the load, before IPOPT sees any start; ``None`` is the way to say "no
    start for this load" (solved from flat and counted, as the NaN network above)."""
    from acopfbench.core.errors import MethodContractError
    _register(monkeypatch, "half_nan", _HalfNaN)
    cfg = make_cfg(cache_dir, "method.name=half_nan", n_samples=100)
    with pytest.raises(MethodContractError, match=r"method 'half_nan' broke the contract: the start of test load 0 "
                                                  r"has NaN or inf in x0 \(positions \[0\]\)"):
        run_in(tmp_path_factory, "half_nan", cfg)


class _HalfCapped(Method):
    """Flat starts; every other one asks IPOPT for at most one iteration, so that solve fails."""

    name = "half_capped"

    def predict(self, test):
        nlp = self.ctx.acopf
        starts = []
        for i in range(len(test)):
            st = flat_start(nlp)
            if i % 2 == 0:
                st = Start("capped", np.array(st.x0, float), options={"max_iter": 1})
            starts.append(st)
        return Prediction(starts=starts, inference_time_s=0.0)


def test_failed_final_solve_recorded_and_not_averaged(cache_dir, tmp_path_factory, monkeypatch):
    _register(monkeypatch, "half_capped", _HalfCapped)
    m, run_dir = run_in(tmp_path_factory, "half_capped", make_cfg(cache_dir, "method.name=half_capped"))
    df = pd.read_parquet(run_dir / "instances.parquet")
    failed = df[df["instance"] % 2 == 0]
    ok = df[df["instance"] % 2 == 1]
    assert (failed["status"] == "Maximum_Iterations_Exceeded").all()
    assert (~failed["success"]).all() and failed["objective"].isna().all()
    assert (failed["iterations"] == 1).all()
    assert json.loads(failed["start_options"].iloc[0]) == {"max_iter": 1}
    assert ok["success"].all()
    assert m["convergence_rate"] == pytest.approx(0.5)
    assert m["global_rate"] == pytest.approx(0.5)
    # the mean is over the converged instances only, and it is the global cost
    assert m["cost_ratio_mean"] == pytest.approx(float(np.mean(ok["objective"] / ok["f_global"])), rel=1e-12)
    assert m["cost_ratio_mean"] == pytest.approx(1.0, abs=1e-6)
    # the paired baselines are not affected by the start's own options
    assert df["flat_success"].all() and df["random_success"].all()


def test_run_ipopt_options_reach_every_solve(cache_dir, tmp_path_factory):
    m, run_dir = run_in(tmp_path_factory, "max_iter_1",
                        make_cfg(cache_dir, "method=flat", "+solver.ipopt.max_iter=1", n_samples=100))
    df = pd.read_parquet(run_dir / "instances.parquet")
    assert (df["status"] == "Maximum_Iterations_Exceeded").all()
    assert not df["flat_success"].any() and not df["random_success"].any()
    assert m["convergence_rate"] == 0.0 and m["global_rate"] == 0.0
    assert math.isnan(m["cost_ratio_mean"])
    on_disk = json.loads((run_dir / "metrics.json").read_text())
    assert on_disk["cost_ratio_mean"] is None and on_disk["convergence_rate"] == 0.0
    ctx = json.loads((run_dir / "context.json").read_text())
    assert ctx["ipopt_options"]["max_iter"] == 1


# ------------------------------------------------------------------------------------------------
# registries
# ------------------------------------------------------------------------------------------------

def test_unknown_method_lists_the_valid_ones():
    with pytest.raises(UnknownMethodError) as ei:
        get_method("nope")
    msg = str(ei.value)
    assert "nope" in msg
    for name in ("lagrangian", "baker2020", "flat", "random", "regression", "iterative", "oracle",
                 "lagrangian_relabel"):
        assert name in msg


def test_unknown_case_lists_the_valid_ones():
    with pytest.raises(UnknownCaseError) as ei:
        load_case("nope")
    msg = str(ei.value)
    assert "nope" in msg
    for name in ("22", "39", "118", "case22loop", "case39", "case118mod"):
        assert name in msg


def test_unknown_case_fails_a_run(cache_dir, tmp_path_factory):
    with pytest.raises(UnknownCaseError):
        run_in(tmp_path_factory, "nope_case", make_cfg(cache_dir, "case=nope", n_samples=40))


# ------------------------------------------------------------------------------------------------
# every other method at tiny size
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("method, extra", [
    ("flat", ()), ("random", ()), ("regression", ()), ("oracle", ()), ("oracle", ("method.dual=false",)),
    ("iterative", ()), ("lagrangian_relabel", ()), pytest.param("lagrangian_relabel", ("method.dual=true",), marks=pytest.mark.slow),  # 4.5 s: make test-slow
    ("label_free", ("method.epochs=20",)),
])
def test_method_runs_with_finite_metrics(cache_dir, tmp_path_factory, method, extra):
    m, run_dir = run_in(tmp_path_factory, method, make_cfg(cache_dir, f"method={method}", *extra,
                                                           n_samples=60, epochs=20))
    assert m["n_test"] == 6
    for k in REQUIRED:
        assert math.isfinite(m[k]), k
    assert m["convergence_rate"] == 1.0
    assert m["cost_ratio_mean"] >= 1.0 - 1e-6  # no method beats the global label
    df = pd.read_parquet(run_dir / "instances.parquet")
    assert len(df) == 6
    if method == "oracle":
        assert m["ipopt_iter_median"] <= (3 if not extra else 6)
        assert m["cost_ratio_mean"] == pytest.approx(1.0, abs=1e-8)
    if method == "flat":  # the same start and options as the paired flat baseline
        assert (df["iterations"] == df["flat_iterations"]).all()
        assert m["iter_ratio_vs_flat_median"] == 1.0
    if method == "random":  # the same seeded start as the paired random baseline
        assert (df["iterations"] == df["random_iterations"]).all()
    if method == "iterative":
        assert "rounds" in df and (df["rounds"] >= 1).all()
    if method == "lagrangian_relabel":
        assert m["train_n_relabelled"] >= 0.9 * m["n_train"]


def test_relabel_with_too_few_relabelled_loads_is_a_dataset_error():
    from acopfbench.core.errors import DatasetError
    from acopfbench.learning.methods.lagrangian_relabel import _require_relabelled
    _require_relabelled(2, 27, 0, {})
    with pytest.raises(DatasetError, match=r"on 0 of the 27 training loads .*Infeasible_Problem_Detected: 27"):
        _require_relabelled(0, 27, 0, {"Infeasible_Problem_Detected": 27})


@pytest.mark.slow
def test_relabel_on_wb2_at_local_frac_1_is_an_input_error(tmp_path):
    """Issue 18's probe: WB2 (its local optimum vanishes above a load factor of about 1.0035),
    every training label local: Algorithm 1 relabels none of them, which is a DatasetError (exit 2
    in the commands), not numpy's ValueError from fitting an empty training set."""
    from acopfbench.core.errors import DatasetError
    from tests.conftest import shared_case
    cfg = make_cfg(tmp_path / "cache", f"case={shared_case('bukhsh/WB2.m')}", "method=lagrangian_relabel",
                   "local_frac=1.0", n_samples=60, epochs=5)
    with pytest.raises(DatasetError, match="method=lagrangian_relabel: Algorithm 1 reached an ACOPF solution on"):
        run(cfg, tmp_path / "run", progress=False)
