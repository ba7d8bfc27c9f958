"""Tests of acopfbench/reporting/leaderboard.py (and its figure, and ``acopfbench-report
report.kind=leaderboard``): from a tracked store of synthetic runs (per-instance tables made to
order, metrics computed by acopfbench/bench/metrics.py), LEADERBOARD.md has one row per method and
one column group per network, each cell the mean over its seeds with its interval, the missing
cells listed, a plugin named with its package and version, and the command of every cell."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mlflow.entities import Metric, Param
from mlflow.tracking import MlflowClient

from acopfbench.bench import metrics
from acopfbench.reporting import leaderboard
from acopfbench.reporting.paper_report import generate_leaderboard

from tests.conftest import mlflow_store
from tests.test_intervals import acopf_instances

REPO = Path(__file__).resolve().parents[1]
SEEDS5 = [0, 1, 2, 3, 4]
#: (case, method) -> seeds; nearest_neighbour on 39 has two seeds only, label_free on 39 none; flat on
#: 39 was run for seeds 0, 1 with an earlier configuration (another model.lr), 2-4 with the latest
CELLS = {("22", "flat"): SEEDS5, ("22", "nearest_neighbour"): SEEDS5, ("22", "label_free"): SEEDS5,
         ("39", "flat"): SEEDS5, ("39", "nearest_neighbour"): [0, 1]}


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("leaderboard")
    uri = mlflow_store(tmp_path_factory, root / "mlflow.db")
    client = MlflowClient(tracking_uri=uri)
    exp = client.create_experiment("acopfbench", artifact_location=str(root / "artifacts"))
    rng = np.random.default_rng(3)
    logged = {}
    for (case, method), seeds in CELLS.items():
        for s in seeds:
            df = acopf_instances(40, rng, p_fail=0.0)
            if method == "flat":
                df["iterations"], df["time_s"] = df.flat_iterations, df.flat_time_s
            m = metrics.compute(df, "acopf")
            d = root / "runs" / f"{case}-{method}-{s}"
            d.mkdir(parents=True)
            df.to_parquet(d / "instances.parquet")
            plugin = method == "nearest_neighbour"
            r = client.create_run(exp, tags={"run_dir": str(d), "acopfbench.overrides":
                                             f"method={method} seed={s} case={case} 'solver.baselines=[flat]' "
                                             f"tracking.uri=sqlite\\:///x.db data.cache_dir=/tmp/c parallel.n_jobs=1"})
            params = {"case": case, "method": method, "local_frac": 0.0, "seed": s,
                      "method_package": "acopfbench-nn" if plugin else "acopfbench",
                      "method_package_version": "0.1.0", "data.cache_dir": f"/tmp/{s}",
                      "model.seed": s,  # a run logs its seed twice: the networks are seeded with it
                      "model.lr": 0.01 if (case, method) == ("39", "flat") and s < 2 else 0.001}
            client.log_batch(r.info.run_id, params=[Param(k, str(v)) for k, v in params.items()],
                             metrics=[Metric(k, float(v), 0, 0) for k, v in m.items()
                                      if not isinstance(v, str) and np.isfinite(v)])
            client.set_terminated(r.info.run_id)
            logged[(case, method, s)] = m
    return uri, logged


@pytest.fixture(scope="module")
def board(store, tmp_path_factory):
    uri, logged = store
    out = tmp_path_factory.mktemp("board")
    res = generate_leaderboard(uri, "acopfbench", out, "acopfbench-report report.kind=leaderboard", n_boot=200)
    return res, out, logged


def _rows(text: str) -> dict[str, list[str]]:
    return {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]]
            for line in text.split("## Commands")[0].splitlines() if line.startswith("| ") and "---" not in line
            and not line.startswith("| method")}


def test_one_row_per_method_one_column_group_per_network(board):
    res, out, _ = board
    text = (out / "LEADERBOARD.md").read_text()
    assert text.splitlines()[2] == "Regenerate: `acopfbench-report report.kind=leaderboard`"
    header = next(line for line in text.splitlines() if line.startswith("| method"))
    groups = [h.strip() for h in header.split("|")[2:-1]]
    assert groups == [f"{n}: {h}" for n in ("case22loop", "case39") for h, _, _ in leaderboard.COLUMNS]
    rows = _rows(text)
    assert list(rows) == ["flat", "label_free", "nearest_neighbour (acopfbench-nn 0.1.0)"]
    assert all(len(c) == 2 * len(leaderboard.COLUMNS) for c in rows.values())
    assert res["runs"] == sum(len(s) for s in CELLS.values()) and res["cells"] == len(CELLS)


def test_a_cell_is_the_mean_over_its_seeds_with_an_interval(board):
    _, out, logged = board
    rows = _rows((out / "LEADERBOARD.md").read_text())
    cell = rows["label_free"][0]  # case22loop: global rate
    want = np.mean([logged[("22", "label_free", s)]["global_rate"] for s in SEEDS5])
    mean, lo, hi = (float(x) for x in cell.replace("[", "").replace("]", "").replace(",", "").split())
    assert mean == pytest.approx(want, abs=5e-4) and lo <= mean <= hi
    it = rows["flat"][3]  # case22loop: iterations vs flat, the flat start against itself
    assert it.startswith("1.00 [1.00, 1.00]")
    pts = pd.read_csv(out / "leaderboard.csv")
    assert {"global_rate_lo", "global_rate_hi", "n_seeds"} <= set(pts.columns)


def test_missing_cells_are_marked_and_listed(board):
    _, out, _ = board
    text = (out / "LEADERBOARD.md").read_text()
    rows = _rows(text)
    nn39 = rows["nearest_neighbour (acopfbench-nn 0.1.0)"][len(leaderboard.COLUMNS)]
    assert nn39.endswith("(2 seeds)")
    assert rows["label_free"][len(leaderboard.COLUMNS)] == "-"
    assert "- case39 x label_free: no finished run" in text
    assert "- case39 x nearest_neighbour: 2 of 5 seeds (seeds 0,1)" in text
    # a cell is one configuration: flat on 39 keeps its three runs of the latest one
    assert rows["flat"][len(leaderboard.COLUMNS)].endswith("(3 seeds)")
    assert "- case39 x flat: 3 of 5 seeds (seeds 2,3,4)" in text
    assert ("- case39 x flat (local_frac 0.00): 2 run(s) of an earlier configuration left out (seeds 0,1, not rerun "
            "with the latest)") in text


def test_each_cell_has_the_command_that_reproduces_it(board):
    _, out, _ = board
    text = (out / "LEADERBOARD.md").read_text()
    assert ("| case22loop | 0.00 | nearest_neighbour | 5 | `acopfbench -m method=nearest_neighbour case=22 "
            "'solver.baselines=[flat]' seed=0,1,2,3,4` |") in text
    assert "tracking.uri" not in text.split("## Commands")[1] and "cache_dir" not in text.split("## Commands")[1]


def test_the_figure_and_its_data(board):
    res, out, _ = board
    assert {"fig_leaderboard.png", "fig_leaderboard.pdf", "fig_leaderboard.csv"} <= set(res["files"])
    data = pd.read_csv(out / "fig_leaderboard.csv")
    assert set(data.metric) == {"global_rate", "cost_ratio_mean", "iter_ratio_vs_flat_median", "speedup_vs_flat_median"}
    row = data[(data.case == "case22loop") & (data.method == "label_free") & (data.metric == "global_rate")].iloc[0]
    assert row.lo <= row["mean"] <= row.hi and row.n_seeds == 5
    assert "![leaderboard](fig_leaderboard.png)" in (out / "LEADERBOARD.md").read_text()


@pytest.mark.slow  # an end-to-end run of 6-17 s: in make test-slow, so that make test stays under 3 min
def test_leaderboard_cli_writes_its_command_at_the_top(store, tmp_path):
    uri, _ = store
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    out = subprocess.run([sys.executable, "-m", "acopfbench.report", f"tracking.uri={uri}", "report.kind=leaderboard",
                          f"report.out_dir={tmp_path / 'lb'}", "report.n_boot=50"], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    text = (tmp_path / "lb" / "LEADERBOARD.md").read_text()
    assert text.splitlines()[2] == (f"Regenerate: `acopfbench-report tracking.uri={uri} report.kind=leaderboard "
                                    f"report.out_dir={tmp_path / 'lb'} report.n_boot=50`")
    assert not (tmp_path / "lb" / "REPORT.md").exists()  # the leaderboard alone
    assert "leaderboard: 22 runs, 5 cells, 3 missing" in out.stdout
