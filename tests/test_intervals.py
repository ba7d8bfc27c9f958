"""Tests of acopfbench/reporting/intervals.py: each metric's definition over test loads against
acopfbench.bench.metrics, the two-stage bootstrap (coverage on synthetic runs, one seed without an
interval, partial points), and that a run's seed drives the split, the local-label choice, the
networks' initialisation and the random starts."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from acopfbench.bench import metrics
from acopfbench.reporting.intervals import STATS, aggregate, fmt, interval, load_pool, metric_of


def acopf_instances(n: int, rng: np.random.Generator, p_fail: float = 0.1, shift: float = 0.0) -> pd.DataFrame:
    fg = rng.uniform(100, 200, n)
    ok = rng.random(n) > p_fail
    local = rng.random(n) < 0.2
    obj = np.where(local, fg * 1.3, fg * (1 + rng.uniform(0, 5e-5, n)))
    obj = np.where(ok, obj, np.nan)
    t = rng.uniform(0.01, 0.02, n) + shift
    return pd.DataFrame({
        "instance": np.arange(n), "sample": rng.permutation(10 * n)[:n], "f_global": fg, "objective": obj,
        "success": ok, "iterations": rng.integers(5, 40, n), "time_s": t, "inference_time_s": 1e-4,
        "fallback": False,
        **{f"{b}_{k}": v for b in ("flat", "random") for k, v in {
            "success": rng.random(n) > 0.05, "objective": fg * np.where(rng.random(n) < 0.1, 1.3, 1.0),
            "iterations": rng.integers(10, 150, n), "time_s": rng.uniform(0.01, 0.1, n)}.items()}})


def pf_instances(n: int, rng: np.random.Generator) -> pd.DataFrame:
    fg = rng.uniform(100, 200, n)
    conv = rng.random(n) > 0.1
    return pd.DataFrame({"instance": np.arange(n), "f_global": fg, "predicted_cost": fg * rng.uniform(0.99, 1.3, n),
                         "pf_converged": conv, "pf_cost": np.where(conv, fg * rng.uniform(1, 1.04, n), np.nan),
                         "max_violation": np.where(conv, rng.uniform(0, 2, n), np.inf), "inference_time_s": 1e-4,
                         "fallback": False, "flat_time_s": 0.01})


@pytest.mark.parametrize("kind", ["acopf", "power_flow"])
def test_every_stat_is_the_metric_of_acopfbench_metrics(kind):
    rng = np.random.default_rng(1)
    df = acopf_instances(300, rng) if kind == "acopf" else pf_instances(300, rng)
    ref = metrics.compute(df, kind)
    checked = 0
    for name in STATS[kind]:
        if name not in ref:
            continue  # a report-only statistic (e.g. time_mean_s): checked below
        got = metric_of(df, name)
        if np.isnan(ref[name]):
            assert np.isnan(got), name
        else:
            assert got == pytest.approx(ref[name], rel=1e-12), name
        checked += 1
    assert checked >= (12 if kind == "acopf" else 6)
    if kind == "acopf":
        assert metric_of(df, "time_mean_s") == pytest.approx((df.time_s + df.inference_time_s).mean(), rel=1e-12)
        assert metric_of(df, "random_time_mean_s") == pytest.approx(df.random_time_s.mean(), rel=1e-12)


def test_a_metric_the_table_lacks_is_nan():
    df = acopf_instances(20, np.random.default_rng(0)).drop(columns=["random_time_s"])
    assert np.isnan(metric_of(df, "speedup_vs_random_mean"))
    assert np.isnan(metric_of(df, "no_such_metric"))
    assert "speedup_vs_random_mean" not in load_pool(df, ["speedup_vs_random_mean"], 10, np.random.default_rng(0))


def test_no_converged_load_gives_nan_cost_not_zero():
    df = acopf_instances(10, np.random.default_rng(0))
    df["success"] = False
    assert np.isnan(metric_of(df, "cost_ratio_mean")) and metric_of(df, "convergence_rate") == 0.0


def test_interval_covers_the_true_mean_at_about_the_level():
    """Synthetic seeds: a seed effect N(0, 0.02^2) plus load noise of SD 0.1 on 100 loads; over
    200 independent 5-seed experiments the 95 % interval holds the true mean 1.0 in 85-100 % of
    them (the percentile bootstrap with 5 seeds is somewhat narrow: 5 seeds are few)."""
    rng = np.random.default_rng(7)
    hits = 0
    trials = 200
    for _ in range(trials):
        pools, vals = [], []
        for _s in range(5):
            x = 1.0 + rng.normal(0, 0.02) + rng.normal(0, 0.1, 100)
            idx = rng.integers(0, 100, size=(400, 100))
            pools.append(x[idx].mean(axis=1))
            vals.append(x.mean())
        lo, hi = interval(pools, 400, rng)
        assert lo < np.mean(vals) < hi
        hits += lo <= 1.0 <= hi
    assert 0.85 <= hits / trials <= 1.0


def test_interval_widens_with_the_seed_spread_and_narrows_with_more_loads():
    rng = np.random.default_rng(3)

    def width(seed_sd, n):
        pools = []
        for s in range(5):
            x = 1.0 + seed_sd * (s - 2) + rng.normal(0, 0.1, n)
            pools.append(x[rng.integers(0, n, size=(500, n))].mean(axis=1))
        lo, hi = interval(pools, 2000, rng)
        return hi - lo

    assert width(0.05, 100) > 3 * width(0.0, 100)
    assert width(0.0, 1600) < 0.5 * width(0.0, 100)


def test_one_seed_has_no_interval_and_nan_is_said():
    rng = np.random.default_rng(0)
    assert all(np.isnan(interval([rng.random(10)], 100, rng)))
    assert all(np.isnan(interval([np.full(5, np.nan), np.full(5, np.nan)], 100, rng)))


def _runs(points: dict[tuple, list[int]], rng) -> tuple[pd.DataFrame, dict]:
    """Synthetic runs: one row per (case, method, local_frac, seed) with logged metrics, and
    their instances by run id."""
    rows, inst = [], {}
    for (case, method, lf), seeds in points.items():
        for s in seeds:
            df = (pf_instances(80, rng) if method == "baker2020" else acopf_instances(80, rng, shift=0.002 * s))
            rid = f"{case}-{method}-{lf}-{s}"
            kind = "power_flow" if method == "baker2020" else "acopf"
            rows.append({"run_id": rid, "case": case, "method": method, "local_frac": lf, "seed": s,
                         **{k: v for k, v in metrics.compute(df, kind).items() if not isinstance(v, str)}})
            inst[rid] = df
    return pd.DataFrame(rows), inst


def test_aggregate_a_partial_sweep():
    """Points with 5, 2 and 1 seeds (a sweep still running): each reports its n; the mean is
    the mean of the runs' logged values; one seed gives the run's value and no interval."""
    rng = np.random.default_rng(11)
    runs, inst = _runs({("case22loop", "lagrangian", 0.0): [0, 1, 2, 3, 4],
                        ("case22loop", "lagrangian", 1.0): [0, 1],
                        ("case22loop", "baker2020", 1.0): [3]}, rng)
    pts = aggregate(runs, lambda r: inst[r.run_id], n_boot=300, seed=0).set_index(["method", "local_frac"])
    assert pts.loc[("lagrangian", 0.0), "n_seeds"] == 5 and pts.loc[("lagrangian", 0.0), "seeds"] == "0,1,2,3,4"
    assert pts.loc[("lagrangian", 1.0), "n_seeds"] == 2
    five = runs[(runs.method == "lagrangian") & (runs.local_frac == 0.0)]
    for m in ("cost_ratio_mean", "global_rate", "speedup_vs_random_mean", "iter_ratio_vs_flat_median"):
        r = pts.loc[("lagrangian", 0.0)]
        assert r[m] == pytest.approx(five[m].mean(), rel=1e-12)
        assert r[f"{m}_sd"] == pytest.approx(five[m].std(ddof=1), rel=1e-9)
        assert r[f"{m}_lo"] <= r[m] <= r[f"{m}_hi"]
    one = pts.loc[("baker2020", 1.0)]
    assert one["interval"] == "none (1 seed)"
    assert np.isnan(one["cost_ratio_mean_lo"]) and np.isnan(one["cost_ratio_mean_sd"])
    assert one["cost_ratio_mean"] == runs[runs.method == "baker2020"].cost_ratio_mean.iloc[0]
    assert fmt(one, "cost_ratio_mean") == f"{one['cost_ratio_mean']:.4f}"  # as the one-seed report today
    assert "[" in fmt(pts.loc[("lagrangian", 0.0)], "cost_ratio_mean")
    assert fmt(one, "speedup_vs_random_mean") == "-"  # a power-flow run has no speed-up


def test_aggregate_is_reproducible_and_missing_instances_fall_back_to_seeds_only():
    rng = np.random.default_rng(5)
    runs, inst = _runs({("case39", "lagrangian", 0.0): [0, 1, 2]}, rng)
    a = aggregate(runs, lambda r: inst[r.run_id], n_boot=200, seed=4)
    b = aggregate(runs, lambda r: inst[r.run_id], n_boot=200, seed=4)
    pd.testing.assert_frame_equal(a, b)
    c = aggregate(runs, lambda r: None if r.seed == 1 else inst[r.run_id], n_boot=200, seed=4)
    assert c.interval.iloc[0] == "seeds only for 1 of 3 runs (instances missing)"
    assert np.isfinite(c.speedup_vs_random_mean_lo.iloc[0])
    assert aggregate(runs.iloc[0:0], lambda r: None).empty


# ------------------------------------------------------------------------------------------------
# the run's seed drives all four random choices
# ------------------------------------------------------------------------------------------------

def _synthetic_dataset(n: int = 60):
    """A labelled dataset of n samples, each with a global and two strictly local solutions."""
    from acopfbench.data.dataset import LabelledDataset
    samples = pd.DataFrame({"sample": np.arange(n), "global_branch": 0, "n_ok": 3, "f_global": 100.0,
                            "pd": [np.ones(2)] * n, "qd": [np.ones(2)] * n})
    sol = pd.DataFrame([{"sample": s, "branch": b, "status": "ok", "label": "global" if b == 0 else "local",
                         "objective": 100.0 + 10 * b} for s in range(n) for b in range(3)])
    return LabelledDataset(samples=samples, solutions=sol, meta={"content": {"case": "synthetic"}})


def test_seed_drives_the_split_and_the_random_local_choice():
    from acopfbench.data.trainset import training_set
    ds = _synthetic_dataset()

    def pick(seed):
        ts = training_set(ds, 1.0, seed=seed, local_choice="random")
        return sorted(ts.test["sample"]), dict(zip(ts.train["sample"], ts.train["label_branch"]))

    assert pick(0) == pick(0)
    (t0, b0), (t1, b1) = pick(0), pick(1)
    assert t0 != t1
    common = set(b0) & set(b1)
    assert len(common) > 10 and any(b0[s] != b1[s] for s in common)  # another local label, same sample
    assert set(b0.values()) == {1, 2}
    worst = training_set(ds, 1.0, seed=0, local_choice="worst")
    assert set(worst.train.label_branch) == {2}


def test_seed_drives_the_networks_initialisation_and_the_random_starts():
    from omegaconf import OmegaConf

    from acopfbench.learning.train_config import TrainConfig
    from acopfbench.learning.methods.base import paired_random_start
    from acopfbench.learning.models import MLPRegressor
    model = OmegaConf.create({"hidden": [8], "max_epochs": 1, "patience": 1, "device": "cpu"})
    x = np.random.default_rng(0).random((40, 3))
    y = x @ np.ones((3, 2))

    def first_layer(seed):
        reg = MLPRegressor(TrainConfig.from_cfg(model, seed))
        reg.fit(x, y)
        return next(reg.net.parameters()).detach().numpy().copy()

    assert TrainConfig.from_cfg(model, 3).seed == 3
    np.testing.assert_array_equal(first_layer(2), first_layer(2))
    assert not np.allclose(first_layer(2), first_layer(3))

    from acopfbench.opf.acopf import ACOPF
    from acopfbench.grid.cases import load_case
    nlp = ACOPF(load_case("22"))
    a, b = paired_random_start(nlp, 0, 5), paired_random_start(nlp, 1, 5)
    np.testing.assert_array_equal(a.x0, paired_random_start(nlp, 0, 5).x0)
    assert not np.allclose(a.x0, b.x0)


def test_a_maximum_is_bootstrapped_over_seeds_only():
    """cost_ratio_max: the interval spans the seeds' maxima, not the (lower) maxima of load
    resamples, so it holds the estimate."""
    rng = np.random.default_rng(8)
    runs, inst = _runs({("case22loop", "lagrangian", 1.0): [0, 1, 2, 3, 4]}, rng)
    r = aggregate(runs, lambda r: inst[r.run_id], n_boot=500, seed=1).iloc[0]
    maxima = runs.cost_ratio_max.to_numpy()
    assert maxima.min() - 1e-12 <= r.cost_ratio_max_lo <= r.cost_ratio_max <= r.cost_ratio_max_hi <= maxima.max() + 1e-12
