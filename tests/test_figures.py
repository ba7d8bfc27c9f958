"""Tests of acopfbench/reporting/paper_figures.py: error bars from the points' intervals (none for one seed), the
39-bus figure over seeds, and the panel that says a figure has no runs."""

from __future__ import annotations

import numpy as np
import pandas as pd

from acopfbench.reporting.paper_figures import _yerr, fig_39_time, fig_cost_ratio


def _points(n_seeds: int) -> pd.DataFrame:
    rows = []
    for method, base in (("lagrangian", 1.0), ("baker2020", 1.1)):
        for k, lf in enumerate((0.0, 0.5, 1.0)):
            m = base + 0.1 * k * (method == "baker2020")
            r = {"case": "case22loop", "method": method, "local_frac": lf, "n_seeds": n_seeds, "n_test": 400,
                 "cost_ratio_mean": m, "global_rate": 1.0 - 0.01 * k, "pf_cost_ratio_mean": 1.0 + 0.01 * k}
            if n_seeds > 1:
                r.update(cost_ratio_mean_lo=m - 0.02, cost_ratio_mean_hi=m + 0.03, global_rate_lo=0.98 - 0.01 * k,
                         global_rate_hi=1.0)
            rows.append(r)
    return pd.DataFrame(rows)


def test_error_bars_are_the_intervals(tmp_path):
    pts = _points(5)
    err = _yerr(pts[pts.method == "baker2020"], "cost_ratio_mean")
    np.testing.assert_allclose(err, [[0.02] * 3, [0.03] * 3])
    files = fig_cost_ratio(pts, "case22loop", tmp_path, "t")
    assert files == ["fig_22bus_cost_ratio.png", "fig_22bus_cost_ratio.pdf", "fig_22bus_cost_ratio.csv"]
    data = pd.read_csv(tmp_path / "fig_22bus_cost_ratio.csv")
    assert {"cost_ratio_mean_lo", "cost_ratio_mean_hi", "global_rate_lo", "n_seeds"} <= set(data.columns)
    assert len(data) == 6


def test_one_seed_has_no_error_bars(tmp_path):
    pts = _points(1)
    assert _yerr(pts, "cost_ratio_mean") is None
    fig_cost_ratio(pts, "case22loop", tmp_path, "t")
    data = pd.read_csv(tmp_path / "fig_22bus_cost_ratio.csv")
    assert "cost_ratio_mean_lo" not in data and len(data) == 6


def test_no_runs_gives_the_same_files(tmp_path):
    empty = pd.DataFrame(columns=["case", "method", "local_frac"])
    assert fig_cost_ratio(empty, "case118mod", tmp_path, "t")[0] == "fig_118bus_cost_ratio.png"
    assert fig_39_time(empty, "", tmp_path)[0] == "fig_39bus_ipopt_time.png"
    assert (tmp_path / "fig_39bus_ipopt_time.csv").read_text().strip() == ""
    assert not (tmp_path / "fig_39bus_ipopt_time_means.csv").exists()


def test_39bus_bars_over_seeds(tmp_path):
    from tests.test_intervals import acopf_instances
    rng = np.random.default_rng(2)
    rows = []
    for method in ("lagrangian", "lagrangian_relabel"):
        for s in (0, 1, 2):
            d = tmp_path / f"{method}-{s}"
            d.mkdir()
            acopf_instances(50, rng, shift=0.001 * s).to_parquet(d / "instances.parquet")
            rows.append({"case": "case39", "method": method, "local_frac": 0.0, "seed": s, "run_dir": str(d),
                         "run_id": f"{method}-{s}"})
    files = fig_39_time(pd.DataFrame(rows), "", tmp_path / "out", n_boot=200)
    assert files[0] == "fig_39bus_ipopt_time.png"
    bars = pd.read_csv(tmp_path / "out" / "fig_39bus_ipopt_time_means.csv")
    assert list(bars.start) == ["random Gaussian start", "flat start", "Algorithm 1 start", "relabelled learned start"]
    assert list(bars.from_runs) == ["lagrangian", "lagrangian", "lagrangian", "lagrangian_relabel"]
    assert (bars.n_seeds == 3).all()
    assert (bars.time_mean_ms_lo < bars.time_mean_ms).all() and (bars.time_mean_ms < bars.time_mean_ms_hi).all()
    inst = pd.read_csv(tmp_path / "out" / "fig_39bus_ipopt_time.csv")
    want = np.mean([pd.read_parquet(tmp_path / f"lagrangian-{s}" / "instances.parquet").random_time_s.mean()
                    for s in range(3)])
    assert abs(bars.time_mean_ms.iloc[0] - 1e3 * want) < 1e-9
    assert len(inst) == 300
