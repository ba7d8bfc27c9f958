"""Tests of acopfbench/bench/metrics.py on per-instance tables built by hand: every metric pinned to the
value worked out from its definition (the docs of metrics.KEYS)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from acopfbench.bench import metrics
from acopfbench.bench.metrics import KEYS, NAN_FOR_POWER_FLOW, compute, documented
from acopfbench.core.tolerances import GLOBAL_RTOL, PF_FEASIBILITY_TOL

REL = 1e-12


def acopf_table() -> pd.DataFrame:
    """Four loads: at the global, 5 % above, a failed solve, 2 % below the label; 0 iterations on
    the last (a start at the optimum); the flat baseline twice as slow (equal on the last) and always
    at the global; one fallback."""
    return pd.DataFrame({
        "f_global": [100.0, 200.0, 100.0, 50.0],
        "objective": [100.0, 210.0, np.nan, 49.0],
        "success": [True, True, False, True],
        "iterations": [10, 20, 40, 0],
        "time_s": [0.1, 0.2, 0.4, 0.1],
        "inference_time_s": [0.05] * 4,
        "fallback": [False, True, False, False],
        "flat_success": [True] * 4,
        "flat_objective": [100.0, 200.0, 100.0, 50.0],
        "flat_iterations": [20, 40, 80, 1],
        "flat_time_s": [0.3, 0.5, 0.9, 0.15],
    })


def test_acopf_cost_ratio_over_converged_loads_only():
    m = compute(acopf_table(), "acopf")
    assert m["n_test"] == 4
    assert m["cost_ratio_mean"] == pytest.approx((1.0 + 1.05 + 0.98) / 3, rel=REL)
    assert m["cost_ratio_max"] == pytest.approx(1.05, rel=REL)


def test_acopf_global_rate_convergence_and_below_label():
    m = compute(acopf_table(), "acopf")
    assert m["global_rate"] == 0.5  # loads 0 and 3 (below the label counts as global)
    assert m["below_label"] == 1
    assert m["convergence_rate"] == 0.75
    assert m["fallback_count"] == 1
    assert m["inference_time_s"] == pytest.approx(0.05, rel=REL)


def test_acopf_ipopt_statistics():
    m = compute(acopf_table(), "acopf")
    assert m["ipopt_iter_median"] == 15.0
    assert m["ipopt_iter_mean"] == 17.5
    assert m["ipopt_time_median_s"] == pytest.approx(0.15, rel=REL)
    assert m["ipopt_time_mean_s"] == pytest.approx(0.2, rel=REL)


def test_acopf_speedups_are_paired_per_load_and_include_inference():
    m = compute(acopf_table(), "acopf")
    # t_method = time_s + 0.05 = [0.15, 0.25, 0.45, 0.15]; flat / method = [2, 2, 2, 1]
    assert m["speedup_vs_flat_mean"] == pytest.approx(1.75, rel=REL)
    assert m["speedup_vs_flat_median"] == pytest.approx(2.0, rel=REL)
    assert m["time_saving_vs_flat_mean"] == pytest.approx(0.375, rel=REL)
    # iterations: [20/10, 40/20, 80/40, 1/max(0, 1)]
    assert m["iter_ratio_vs_flat_median"] == 2.0
    assert m["iter_ratio_vs_flat_mean"] == 1.75
    assert m["flat_convergence_rate"] == 1.0 and m["flat_global_rate"] == 1.0
    assert m["flat_ipopt_time_median_s"] == pytest.approx(0.4, rel=REL)
    assert m["flat_ipopt_iter_median"] == 30.0
    assert not any(k.startswith("random_") or k.endswith("_vs_random_mean") for k in m)  # no random baseline


def test_acopf_global_rate_tolerance_edges():
    df = acopf_table()
    df["objective"] = [100.0 * (1 + 0.5 * GLOBAL_RTOL), 200.0 * (1 + 2 * GLOBAL_RTOL), np.nan, 50.0]
    m = compute(df, "acopf")
    assert m["global_rate"] == 0.5 and m["below_label"] == 0


def test_acopf_nothing_converged_gives_nan_costs():
    df = acopf_table()
    df["success"] = False
    m = compute(df, "acopf")
    assert math.isnan(m["cost_ratio_mean"]) and math.isnan(m["cost_ratio_max"])
    assert m["global_rate"] == 0.0 and m["convergence_rate"] == 0.0


def power_flow_table() -> pd.DataFrame:
    """Three loads: predicted cost within the tolerance of the global, 30 % above, at the global
    but with a failed power flow (and a fallback)."""
    return pd.DataFrame({
        "f_global": [100.0, 100.0, 200.0],
        "predicted_cost": [100.005, 130.0, 200.0],
        "pf_converged": [True, True, False],
        "pf_cost": [101.0, 131.0, np.nan],
        "max_violation": [0.0, 0.5, np.inf],
        "inference_time_s": [0.01] * 3,
        "fallback": [False, False, True],
        "flat_time_s": [0.1, 0.2, 0.3],
        "flat_iterations": [10, 20, 30],
    })


def test_power_flow_cost_ratio_is_the_predicted_cost_over_all_loads():
    m = compute(power_flow_table(), "power_flow")
    assert m["cost_ratio_mean"] == pytest.approx((1.00005 + 1.3 + 1.0) / 3, rel=REL)
    assert m["cost_ratio_max"] == pytest.approx(1.3, rel=REL)
    assert m["global_rate"] == pytest.approx(2 / 3, rel=REL)


def test_power_flow_keys():
    m = compute(power_flow_table(), "power_flow")
    assert m["convergence_rate"] == pytest.approx(2 / 3, rel=REL)
    assert m["pf_cost_ratio_mean"] == pytest.approx((1.01 + 1.31) / 2, rel=REL)
    assert m["pf_cost_ratio_max"] == pytest.approx(1.31, rel=REL)
    assert math.isnan(m["max_violation"])  # a failed power flow: infinite violation, reported NaN
    assert m["max_violation_median"] == pytest.approx(0.25, rel=REL)
    assert m["feasible_rate"] == pytest.approx(1 / 3, rel=REL)
    assert m["fallback_count"] == 1
    assert m["flat_ipopt_time_median_s"] == pytest.approx(0.2, rel=REL)
    for k in NAN_FOR_POWER_FLOW:
        assert math.isnan(m[k]), k
    assert "flat_global_rate" not in m and "pf_cost_ratio_mean" not in compute(acopf_table(), "acopf")


def test_power_flow_feasible_rate_threshold():
    df = power_flow_table()
    df["max_violation"] = [PF_FEASIBILITY_TOL, 2 * PF_FEASIBILITY_TOL, np.inf]
    m = compute(df, "power_flow")
    assert m["feasible_rate"] == pytest.approx(1 / 3, rel=REL)
    df["pf_converged"] = True
    df["max_violation"] = [0.0, 0.1, 0.3]
    assert compute(df, "power_flow")["max_violation"] == pytest.approx(0.3, rel=REL)


def test_every_computed_key_is_documented():
    keys = set(compute(acopf_table(), "acopf")) | set(compute(power_flow_table(), "power_flow"))
    undocumented = sorted(k for k in keys if not documented(k))
    assert not undocumented
    assert not documented("cost_ratio_median") and not documented("speedup_vs_oracle_mean")
    assert documented("random_global_rate") and documented("train_nn1_val_loss")


def _with_default(default_times):
    df = acopf_table()
    df["default_success"] = True
    df["default_objective"] = df["f_global"]
    df["default_iterations"] = [30, 30, 30, 30]
    df["default_time_s"] = default_times
    return df


def test_speedup_vs_best_against_default_when_its_median_is_lower():
    """flat times [0.3, 0.5, 0.9, 0.15] (median 0.4); default [0.2, 0.25, 1.5, 0.3] (median 0.275):
    default is the best baseline although flat is faster on two loads.  Method times incl. the
    0.05 s inference: [0.15, 0.25, 0.45, 0.15]."""
    m = compute(_with_default([0.2, 0.25, 1.5, 0.3]), "acopf")
    assert m["best_baseline"] == "default" and m["best_baseline_is_default"] == 1.0
    ratios = np.array([0.2 / 0.15, 0.25 / 0.25, 1.5 / 0.45, 0.3 / 0.15])
    assert m["speedup_vs_best_median"] == pytest.approx(np.median(ratios), rel=REL)
    assert m["speedup_vs_best_median"] == pytest.approx((2.0 + 0.2 / 0.15) / 2, rel=REL)
    assert m["speedup_vs_best_mean"] == pytest.approx(ratios.mean(), rel=REL)
    assert m["default_ipopt_time_median_s"] == pytest.approx(0.275, rel=REL)
    assert m["speedup_vs_default_median"] == pytest.approx(m["speedup_vs_best_median"], rel=REL)
    assert m["speedup_vs_flat_median"] == pytest.approx(np.median([2.0, 2.0, 2.0, 1.0]), rel=REL)
    assert all(documented(k) for k in m)


def test_speedup_vs_best_against_flat_when_its_median_is_lower_or_equal():
    m = compute(_with_default([0.4, 0.6, 1.0, 0.2]), "acopf")  # median 0.5 > flat's 0.4
    assert m["best_baseline"] == "flat" and m["best_baseline_is_default"] == 0.0
    assert m["speedup_vs_best_median"] == pytest.approx(m["speedup_vs_flat_median"], rel=REL)
    assert m["speedup_vs_best_mean"] == pytest.approx(m["speedup_vs_flat_mean"], rel=REL)
    tie = compute(_with_default([0.3, 0.5, 0.9, 0.15][::-1]), "acopf")  # same median 0.4: flat
    assert tie["best_baseline"] == "flat"


def test_no_best_baseline_without_both_flat_and_default():
    m = compute(acopf_table(), "acopf")
    assert not any(k.startswith("speedup_vs_best") or k.startswith("best_baseline") for k in m)
    df = _with_default([0.2, 0.25, 1.5, 0.3]).drop(columns=[c for c in acopf_table() if c.startswith("flat_")])
    m = compute(df, "acopf")
    assert "best_baseline" not in m and "speedup_vs_default_median" in m


def test_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="unknown method kind 'ipopt'"):
        compute(acopf_table(), "ipopt")
    assert set(metrics.KINDS) == {"acopf", "power_flow"}
    assert all(isinstance(v, str) and v for v in KEYS.values())
