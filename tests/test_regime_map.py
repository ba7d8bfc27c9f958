"""Tests of acopfbench/reporting/regime_map.py (its figure, and ``acopfbench-report
report.kind=regime_map``): on synthetic runs whose per-test-load tables are made to order (no solve),
a bin's 2+ optima share and each method's global rate are the numbers worked out by hand, with the
Wilson interval of the published formula where a bin has one seed and the bootstrap's where it has
two; runs without a load factor are left out and listed; REGIME_MAP.md, regime_map.csv and the
figure are written, and a store with no run that has a load factor says what to run."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mlflow.entities import Param
from mlflow.tracking import MlflowClient

from acopfbench.reporting import regime_map
from acopfbench.reporting.regime_map import BOOT, SHARE, WILSON_ONE_SEED, build, generate, render

from tests.conftest import mlflow_store

REPO = Path(__file__).resolve().parents[1]
CMD = "acopfbench-report report.kind=regime_map"
#: six test loads: three in [0.90, 1.00), three in [1.00, 1.10] with two bins
LF = [0.90, 0.92, 0.95, 1.05, 1.08, 1.10]
NOPT = [1, 1, 2, 2, 3, -1]  # bin 0: 1 of 3 with 2+ optima; bin 1: 2 of the 2 known
NAN = float("nan")
#: per run: (case, sampler, method, seed, status, final cost / global cost per load, success per
#: load); None: a table without load_factor (a run tracked before it was recorded)
RUNS = {
    # hits [1, 1, 0 | 1, 0, 1]: 5e-5 above the global is the global (1e-4), a failure is not
    "lag0": ("case22loop", "uniform_per_bus", "lagrangian", 0, "FINISHED",
             [1, 1 + 5e-5, 1.3, 1, NAN, 1], [1, 1, 1, 1, 0, 1]),
    # hits [1, 1, 1 | 0, 0, 1]: 2e-4 above is not
    "lag1": ("case22loop", "uniform_per_bus", "lagrangian", 1, "FINISHED",
             [1, 1, 1, 1 + 2e-4, 1.3, 1], [1] * 6),
    # a failed run of a third seed: never mapped (it would pull both bins to 0)
    "lag2": ("case22loop", "uniform_per_bus", "lagrangian", 2, "FAILED", [1.3] * 6, [0] * 6),
    # one seed, hits [1, 0, 0 | 1, 1, 1]
    "flat0": ("case22loop", "uniform_per_bus", "flat", 0, "FINISHED", [1, 1.3, 1.3, 1, 1, 1], [1] * 6),
    "old_reg": ("case22loop", "uniform_per_bus", "regression", 0, "FINISHED", None, None),
    "old_39": ("case39", "uniform_per_bus", "flat", 0, "FINISHED", None, None),
    # the same case under another sampler: another network, with its own bins
    "glocal": ("case22loop", "glocal", "flat", 0, "FINISHED", [1, 1.3], [1, 1]),
}


def _table(key: str) -> pd.DataFrame:
    case, smp, method, seed, status, ratio, ok = RUNS[key]
    n = len(ratio) if ratio is not None else 4
    fg = 100.0 + np.arange(n)
    df = pd.DataFrame({"instance": np.arange(n), "sample": np.arange(n), "f_global": fg,
                       "objective": fg * np.asarray(ratio if ratio is not None else [1] * n, float),
                       "success": np.asarray(ok if ok is not None else [1] * n, bool)})
    if ratio is None:
        return df
    if smp == "glocal":
        return df.assign(load_factor=[1.5, 1.6], n_optima=[2, 2])
    return df.assign(load_factor=LF, n_optima=NOPT)


def _runs(keys=None) -> pd.DataFrame:
    rows = []
    for i, (k, (case, smp, method, seed, status, _, _)) in enumerate(RUNS.items()):
        if keys is None or k in keys:
            rows.append({"run_id": k, "start_time": i, "status": status, "case": case, "sampler": smp,
                         "method": method, "local_frac": 0.0, "seed": seed, "point_key": "same"})
    return pd.DataFrame(rows)


@pytest.fixture(scope="module")
def rm():
    return build(_runs(), lambda r: _table(r.run_id), CMD, bins=2, n_boot=400, seed=0)


def _row(rm, net, series, b):
    d = rm.rows
    return d[(d.network == net) & (d.series == series) & (d.bin == b)].iloc[0]


NET = "case22loop (uniform_per_bus)"


def test_a_bins_share_counts_each_distinct_load_once_with_its_wilson_interval(rm):
    s0, s1 = _row(rm, NET, SHARE, 0), _row(rm, NET, SHARE, 1)
    assert (s0.lf_lo, s0.lf_hi, s1.lf_lo, s1.lf_hi) == pytest.approx((0.90, 1.00, 1.00, 1.10))
    # the same six loads in three runs: three per bin, not nine
    assert (s0.n_loads, s0.n_known, s1.n_loads, s1.n_known) == (3, 3, 3, 2)
    assert s0.value == pytest.approx(1 / 3) and s1.value == 1.0
    # Wilson 95 % of 1/3 and 2/2 (e.g. statsmodels' proportion_confint(method="wilson"))
    assert (s0.lo, s0.hi) == pytest.approx((0.0615, 0.7923), abs=1e-4)
    assert (s1.lo, s1.hi) == pytest.approx((0.3424, 1.0), abs=1e-4)


def test_a_methods_global_rate_is_the_mean_over_its_seeds_in_the_bin(rm):
    a0, a1 = _row(rm, NET, "lagrangian", 0), _row(rm, NET, "lagrangian", 1)
    assert a0.value == pytest.approx((2 / 3 + 1) / 2) and a1.value == pytest.approx((2 / 3 + 1 / 3) / 2)
    assert (a0.n_seeds, a0.n_loads) == (2, 6)  # the failed seed 2 is not mapped
    for r in (a0, a1):
        assert r.interval == BOOT and 0 <= r.lo < r.value < r.hi <= 1
    f0, f1 = _row(rm, NET, "flat", 0), _row(rm, NET, "flat", 1)
    assert f0.value == pytest.approx(1 / 3) and f1.value == 1.0 and f0.interval == WILSON_ONE_SEED
    assert (f0.lo, f0.hi) == pytest.approx((0.0615, 0.7923), abs=1e-4)
    assert (f1.lo, f1.hi) == pytest.approx((0.4385, 1.0), abs=1e-4)


def test_another_sampler_is_another_network_with_its_own_bins(rm):
    assert rm.networks == [NET, "case22loop (glocal)"]
    g = rm.rows[rm.rows.network == "case22loop (glocal)"]
    assert sorted(set(zip(g.lf_lo, g.lf_hi))) == [pytest.approx((1.5, 1.55)), pytest.approx((1.55, 1.6))]
    assert list(g[g.series == "flat"].value) == [1.0, 0.0]


def test_runs_without_a_load_factor_are_left_out_and_listed(rm):
    assert "regression" not in set(rm.rows.method) and not (rm.rows.case == "case39").any()
    assert rm.n_skipped == 2 and set(rm.runs.run_id) == {"lag0", "lag1", "flat0", "glocal"}
    text = render(rm, "regime_map.png")
    assert "- case22loop (uniform_per_bus) x regression (local_frac 0.00): 1 run(s), no load_factor (seeds 0)" in text
    assert "- case39 (uniform_per_bus) x flat (local_frac 0.00): 1 run(s), no load_factor (seeds 0)" in text


def test_only_old_runs_give_no_map_and_say_what_to_run():
    rm = build(_runs(["old_reg", "old_39"]), lambda r: _table(r.run_id), CMD, bins=2, n_boot=50)
    assert not len(rm.rows) and rm.networks == [] and rm.n_skipped == 2
    text = render(rm)
    assert text.splitlines()[2] == f"Regenerate: `{CMD}`"
    assert "acopfbench -m experiment=wide" in text and "![" not in text


def test_the_global_rate_of_a_power_flow_method_is_its_predicted_cost_at_the_global():
    fg = 100.0 + np.arange(6)
    pf = pd.DataFrame({"instance": np.arange(6), "sample": np.arange(6), "f_global": fg,
                       "predicted_cost": fg * np.array([1, 1.001, 1, 1, 1, 1 - 5e-5]), "pf_converged": True,
                       "pf_cost": fg, "max_violation": 0.0, "load_factor": LF, "n_optima": NOPT})
    runs = pd.DataFrame([{"run_id": "b", "start_time": 0, "case": "case22loop", "method": "baker2020",
                          "local_frac": 0.0, "seed": 0}])
    rm = build(runs, lambda r: pf, CMD, bins=2, n_boot=50)
    net = "case22loop (uniform_per_bus)"  # no sampler recorded: the paper's
    assert _row(rm, net, "baker2020", 0).value == pytest.approx(2 / 3) and _row(rm, net, "baker2020", 1).value == 1.0


def test_bins_span_the_observed_range_and_close_the_last():
    e = regime_map.edges(np.array([0.8, 1.0, 1.2]), 4)
    assert e == pytest.approx([0.8, 0.9, 1.0, 1.1, 1.2])
    assert list(regime_map.bin_of(np.array([0.8, 0.8999, 0.9, 1.2]), e)) == [0, 0, 1, 3]
    assert len(regime_map.edges(np.array([1.0, 1.0]), 8)) == 2  # one load factor: one bin


def test_the_table_has_a_row_per_bin_and_a_column_per_method(rm):
    lines = regime_map.table(rm, NET)
    assert lines[0] == "| load factor | n loads | 2+ optima share | flat | lagrangian |"
    assert lines[2].startswith("| [0.900, 1.000) | 3 | 0.333 [0.061, 0.792] | 0.333 [0.061, 0.792]* | 0.833 [")
    assert lines[3].startswith("| [1.000, 1.100] | 3 | 1.000 [0.342, 1.000] (2 of 3 known) | 1.000 [0.439, 1.000]* |")


# ------------------------------------------------------------------------------------------------
# from a tracked store: the files
# ------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """An MLflow store with the runs of :data:`RUNS` (experiment ``acopfbench``) and with the old
    runs alone (experiment ``old``), each run's instances in its run directory."""
    root = tmp_path_factory.mktemp("regime-map")
    uri = mlflow_store(tmp_path_factory, root / "mlflow.db")
    client = MlflowClient(tracking_uri=uri)
    for exp_name, keys in (("acopfbench", list(RUNS)), ("old", ["old_reg", "old_39"])):
        exp = client.create_experiment(exp_name, artifact_location=str(root / f"artifacts-{exp_name}"))
        for k in keys:
            case, smp, method, seed, status, _, _ = RUNS[k]
            d = root / exp_name / k
            d.mkdir(parents=True)
            _table(k).to_parquet(d / "instances.parquet")
            r = client.create_run(exp, tags={"run_dir": str(d)})
            params = {"case": {"case22loop": "22", "case39": "39"}[case], "method": method, "local_frac": 0.0,
                      "seed": seed, "sampler": smp}
            client.log_batch(r.info.run_id, params=[Param(p, str(v)) for p, v in params.items()])
            client.set_terminated(r.info.run_id, status=status)
    return uri


def test_the_report_writes_its_markdown_table_and_figure(store, tmp_path):
    res = generate(store, "acopfbench", tmp_path, CMD, bins=2, n_boot=100)
    assert set(res["files"]) == {"REGIME_MAP.md", "regime_map.png", "regime_map.pdf", "regime_map.csv"}
    assert res["runs"] == 4 and res["networks"] == 2 and res["skipped"] == 2 and not res["message"]
    png = (tmp_path / "regime_map.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    assert (tmp_path / "regime_map.pdf").read_bytes()[:4] == b"%PDF"
    text = (tmp_path / "REGIME_MAP.md").read_text()
    assert text.splitlines()[2] == f"Regenerate: `{CMD}`"
    assert f"## {NET}" in text and "## case22loop (glocal)" in text and "![regime map](regime_map.png)" in text
    assert "| [0.900, 1.000) | 3 | 0.333 [0.061, 0.792] | 0.333 [0.061, 0.792]* | 0.833 [" in text
    csv = pd.read_csv(tmp_path / "regime_map.csv")
    assert list(csv.columns) == regime_map.COLUMNS
    lag = csv[(csv.network == NET) & (csv.series == "lagrangian")].sort_values("bin")
    assert list(lag.value) == pytest.approx([5 / 6, 0.5]) and list(lag.n_seeds) == [2, 2]


def test_a_store_without_load_factors_gets_only_the_message(store, tmp_path):
    res = generate(store, "old", tmp_path, CMD, bins=2, n_boot=50)
    assert res["files"] == ["REGIME_MAP.md"] and res["runs"] == 0 and res["skipped"] == 2
    assert "acopfbench -m experiment=wide" in res["message"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["REGIME_MAP.md"]


@pytest.mark.slow  # two subprocesses of 3-10 s each: in make test-slow
def test_regime_map_cli_says_what_to_run_and_refuses_zero_bins(store, tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    base = [sys.executable, "-m", "acopfbench.report", f"tracking.uri={store}", "report.experiment=old",
            f"report.out_dir={tmp_path / 'rm'}", f"hydra.run.dir={tmp_path / 'hydra'}"]
    res = subprocess.run([*base, "report.kind=regime_map", "report.n_boot=20"], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    lines = [x for x in res.stdout.splitlines() if x.startswith("[acopfbench.report]")]
    assert len(lines) == 1 and "acopfbench -m experiment=wide" in lines[0], res.stdout
    assert sorted(p.name for p in (tmp_path / "rm").iterdir()) == ["REGIME_MAP.md"]  # the regime map alone
    bad = subprocess.run([*base, "report.kind=regime_map", "report.bins=0"], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "report.bins=0" in bad.stderr, bad.stderr[-3000:]
