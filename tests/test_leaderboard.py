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
from acopfbench.reporting.intervals import metric_of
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
    assert "- case39 x label_free: no run" in text  # never run: not a failure, not unfinished
    assert "- case39 x nearest_neighbour: 2 of 5 seeds (seeds 0,1)" in text
    # a cell is one configuration: flat on 39 keeps its three runs of the latest one
    assert rows["flat"][len(leaderboard.COLUMNS)].endswith("(3 seeds)")
    assert "- case39 x flat: 3 of 5 seeds (seeds 2,3,4)" in text
    assert ("- case39 x flat (local_frac 0.00): 2 run(s) of an earlier configuration left out (seeds 0,1, not rerun "
            "with the latest)") in text


def test_each_cell_has_the_command_that_reproduces_it(board):
    _, out, _ = board
    text = (out / "LEADERBOARD.md").read_text()
    assert ("| case22loop | uniform_per_bus | 0.00 | nearest_neighbour | 5 | `acopfbench -m method=nearest_neighbour case=22 "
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
    assert "leaderboard: 22 runs, 5 cells, 6 missing" in out.stdout


# ---------------------------------------------------------------------------------------------
# the regimes' columns, failed runs and the wide regimes, on a store of hand-made 4-load tables
# ---------------------------------------------------------------------------------------------

def four_loads(cost_ratio, n_optima=None) -> pd.DataFrame:
    """A per-test-load table of 4 loads (global cost 100): ``cost_ratio`` per load (NaN: the solve
    failed), ``n_optima`` per load (None: a table of a run logged before it had the column)."""
    ratio = np.asarray(cost_ratio, float)
    n = len(ratio)
    df = pd.DataFrame({"instance": np.arange(n), "sample": np.arange(n), "f_global": 100.0,
                       "objective": 100.0 * ratio, "success": np.isfinite(ratio), "iterations": 10,
                       "time_s": 0.01, "inference_time_s": 1e-4, "fallback": False,
                       **{f"{b}_{k}": v for b in ("flat", "random") for k, v in
                          {"success": True, "objective": 100.0, "iterations": 20, "time_s": 0.02}.items()}})
    if n_optima is not None:
        df["load_factor"], df["n_optima"] = 1.0, np.asarray(n_optima, int)
    return df


GLOBAL, LOCAL, FAIL = 1.0, 1.3, np.nan
#: (case, method, sampler or None (not logged), seed, status) -> the run's 4 loads (FINISHED only)
REGIME_RUNS = {
    # the brief's example: 2 of 4 loads with 2 optima, one of them solved to the global; one load failed
    ("22", "lagrangian", None, 0, "FINISHED"): four_loads([GLOBAL, LOCAL, GLOBAL, FAIL], [2, 2, 1, 1]),
    # one load of unknown count (-1): the 2+ share is over the 3 known, the 2+ global rate 2 of 3
    ("22", "nearest_neighbour", None, 0, "FINISHED"): four_loads([GLOBAL, GLOBAL, LOCAL, GLOBAL], [2, 3, 2, -1]),
    # an older run: no load_factor / n_optima columns
    ("22", "flat", None, 0, "FINISHED"): four_loads([GLOBAL, GLOBAL, FAIL, LOCAL]),
    # two seeds: intervals over seeds and loads for the new columns too
    ("39", "lagrangian", "uniform_per_bus", 0, "FINISHED"): four_loads([GLOBAL, LOCAL, GLOBAL, GLOBAL], [2, 2, 1, 1]),
    ("39", "lagrangian", "uniform_per_bus", 1, "FINISHED"): four_loads([GLOBAL, GLOBAL, GLOBAL, FAIL], [2, 2, 2, 1]),
    # flat on 39: seed 0 finished, seed 1 failed; regression on 22: both seeds failed, never on 39
    ("39", "flat", "uniform_per_bus", 0, "FINISHED"): four_loads([GLOBAL] * 4, [1, 1, 1, 1]),
    ("39", "flat", "uniform_per_bus", 1, "FAILED"): None,
    ("22", "regression", "uniform_per_bus", 0, "FAILED"): None,
    ("22", "regression", "uniform_per_bus", 1, "KILLED"): None,
    # a glocal draw on 22 (seed 0, as the paper's lagrangian run: it must not replace it) and on 1354
    ("22", "lagrangian", "glocal", 0, "FINISHED"): four_loads([GLOBAL] * 4, [1, 1, 1, 1]),
    ("pglib_opf_case1354_pegase.m", "flat", "glocal", 0, "FINISHED"): four_loads([GLOBAL, FAIL, GLOBAL, GLOBAL],
                                                                                 [1, 1, 2, 1]),
}


@pytest.fixture(scope="module")
def regimes(tmp_path_factory):
    root = tmp_path_factory.mktemp("regimes")
    uri = mlflow_store(tmp_path_factory, root / "mlflow.db")
    client = MlflowClient(tracking_uri=uri)
    exp = client.create_experiment("acopfbench", artifact_location=str(root / "artifacts"))
    t = 1_000_000
    # lagrangian on 22, seed 0, failed first and was rerun: its later finished run unmarks it
    first = client.create_run(exp, start_time=t)
    client.log_batch(first.info.run_id, params=[Param(k, v) for k, v in
                                                {"case": "22", "method.name": "lagrangian", "local_frac": "0.0",
                                                 "seed": "0"}.items()])
    client.set_terminated(first.info.run_id, status="FAILED")
    for (case, method, sampler, s, status), df in REGIME_RUNS.items():
        t += 1000
        d = root / "runs" / f"{Path(case).stem}-{method}-{sampler}-{s}"
        d.mkdir(parents=True)
        r = client.create_run(exp, start_time=t, tags={"run_dir": str(d)})
        params = {"case": case, "method.name": method, "local_frac": 0.0, "seed": s}  # the config's, logged first
        params.update({"data.sampler.name": sampler} if sampler else {})
        ms = {}
        if status == "FINISHED":  # a job logs its method and its context's sampler when it ends
            df.to_parquet(d / "instances.parquet")
            params.update({"method": method, **({"sampler": sampler} if sampler else {})})
            ms = {k: v for k, v in metrics.compute(df, "acopf").items() if not isinstance(v, str) and np.isfinite(v)}
        client.log_batch(r.info.run_id, params=[Param(k, str(v)) for k, v in params.items()],
                         metrics=[Metric(k, float(v), 0, 0) for k, v in ms.items()])
        client.set_terminated(r.info.run_id, status=status)
    out = tmp_path_factory.mktemp("regimes-board")
    res = generate_leaderboard(uri, "acopfbench", out, "acopfbench-report report.kind=leaderboard", n_boot=200,
                               min_seeds=2)
    return uri, res, out, (out / "LEADERBOARD.md").read_text()


def _section(text: str, heading: str) -> str:
    """The text under ``heading`` (a whole line) up to the next heading of any level."""
    lines = text.splitlines()
    start = lines.index(heading) + 1
    end = next((i for i in range(start, len(lines)) if lines[i].startswith("#")), len(lines))
    return "\n".join(lines[start:end])


def _cells(section: str) -> dict[tuple[str, str], str]:
    """(method row, column header) -> cell of the one table in ``section``."""
    lines = [line for line in section.splitlines() if line.startswith("| ")]
    head = [h.strip() for h in lines[0].split("|")[2:-1]]
    return {(row.split("|")[1].strip(), h): c.strip() for row in lines[1:]
            for h, c in zip(head, row.split("|")[2:-1])}


def _number(cell: str) -> float:
    return float(cell.split()[0])


def test_the_regime_stats_on_four_loads():
    df = four_loads([GLOBAL, LOCAL, GLOBAL, FAIL], [2, 2, 1, 1])
    assert metric_of(df, "convergence_rate") == pytest.approx(0.75)
    assert metric_of(df, "multi_optima_rate") == pytest.approx(0.5)
    assert metric_of(df, "multi_optima_global_rate") == pytest.approx(0.5)
    assert metric_of(df, "global_rate") == pytest.approx(0.5)
    unknown = four_loads([GLOBAL, GLOBAL, LOCAL, GLOBAL], [2, 3, 2, -1])
    assert metric_of(unknown, "multi_optima_rate") == pytest.approx(1.0)  # of the 3 loads of known count
    assert metric_of(unknown, "multi_optima_global_rate") == pytest.approx(2 / 3)
    single = four_loads([GLOBAL] * 4, [1, 1, 1, 1])
    assert metric_of(single, "multi_optima_rate") == 0.0 and np.isnan(metric_of(single, "multi_optima_global_rate"))
    old = four_loads([GLOBAL] * 4)
    assert np.isnan(metric_of(old, "multi_optima_rate")) and np.isnan(metric_of(old, "multi_optima_global_rate"))


def test_the_new_columns_of_a_cell(regimes):
    _, _, _, text = regimes
    cells = _cells(_section(text, "## local_frac = 0.00"))
    lag = {h: cells[("lagrangian", f"case22loop: {h}")] for h in ("convergence", "2+ optima",
                                                                  "global rate on 2+ optima", "global rate")}
    assert {h: _number(c) for h, c in lag.items()} == {"convergence": 0.75, "2+ optima": 0.5,
                                                      "global rate on 2+ optima": 0.5, "global rate": 0.5}
    nn = cells[("nearest_neighbour", "case22loop: global rate on 2+ optima")]
    assert _number(nn) == pytest.approx(0.667, abs=1e-9) and _number(cells[("nearest_neighbour",
                                                                           "case22loop: 2+ optima")]) == 1.0
    # two seeds: the mean over them with an interval, as every other column
    two = cells[("lagrangian", "case39: global rate on 2+ optima")]  # seed 0: 1 of 2, seed 1: 3 of 3
    mean, lo, hi = (float(x) for x in two.replace("[", "").replace("]", "").replace(",", "").split())
    assert mean == pytest.approx(0.75, abs=5e-4) and lo <= mean <= hi and lo < hi
    pts = pd.read_csv(regimes[2] / "leaderboard.csv")
    row = pts[(pts.case == "case22loop") & (pts.method == "lagrangian") & (pts.sampler == "uniform_per_bus")].iloc[0]
    assert (row.convergence_rate, row.multi_optima_rate, row.multi_optima_global_rate) == (0.75, 0.5, 0.5)
    assert {"multi_optima_global_rate_lo", "multi_optima_global_rate_hi", "convergence_rate_lo"} <= set(pts.columns)


def test_a_run_without_the_new_columns_gives_a_dash(regimes):
    cells = _cells(_section(regimes[3], "## local_frac = 0.00"))
    assert cells[("flat", "case22loop: 2+ optima")] == "-"
    assert cells[("flat", "case22loop: global rate on 2+ optima")] == "-"
    assert _number(cells[("flat", "case22loop: convergence")]) == 0.75  # convergence needs no n_optima
    # a table with the column but no load of 2+ optima: the share 0, the rate on them '-'
    assert _number(cells[("flat", "case39: 2+ optima")]) == 0.0
    assert cells[("flat", "case39: global rate on 2+ optima")] == "-"


def test_a_failed_run_marks_its_cell(regimes):
    _, res, _, text = regimes
    paper = _section(text, "## local_frac = 0.00")
    cells = _cells(paper)
    assert cells[("flat", "case39: global rate")] == "1.000 (1 seed) failed (seeds 1)"
    assert cells[("regression", "case22loop: global rate")] == "failed (seeds 0); killed (seeds 1)"
    assert cells[("regression", "case39: global rate")] == "-"
    assert "- case39 x flat: 1 of 2 seeds (seeds 0); failed (seeds 1)" in paper
    assert "- case22loop x regression: no finished run; failed (seeds 0); killed (seeds 1)" in paper
    assert "- case39 x regression: no run" in paper  # never run: not a failure
    assert "- case118mod x flat: no run" in paper  # the paper's three networks, with a run or not
    # a seed that failed and was rerun to the end is not marked
    assert "failed" not in cells[("lagrangian", "case22loop: global rate")]
    assert not any("lagrangian" in line and "failed" in line for line in paper.splitlines())


def test_a_wide_regime_run_is_in_its_own_section_only(regimes):
    _, _, _, text = regimes
    paper, wide = text.split("## Wide regimes")
    assert "glocal" not in paper
    assert "pglib_opf_case1354_pegase" not in paper
    glocal = _cells(_section(text, "### glocal, local_frac = 0.00"))
    assert set(h.split(":")[0] for _, h in glocal) == {"case22loop", "pglib_opf_case1354_pegase"}
    assert _number(glocal[("lagrangian", "case22loop: global rate")]) == 1.0
    assert _number(glocal[("lagrangian", "case22loop: 2+ optima")]) == 0.0
    assert _number(glocal[("flat", "pglib_opf_case1354_pegase: convergence")]) == 0.75
    # the paper's lagrangian on 22 (seed 0) is its own run, not replaced by the later glocal one
    assert _number(_cells(_section(text, "## local_frac = 0.00"))[("lagrangian", "case22loop: global rate")]) == 0.5
    assert "| case22loop | glocal | 0.00 | lagrangian | 1 |" in wide


def test_the_first_columns_keep_their_intervals(store):
    """The regime columns are bootstrapped apart: the first five columns' numbers and intervals are
    those of an aggregate over those five alone (what the leaderboard gave before them)."""
    from acopfbench.reporting.intervals import aggregate
    from acopfbench.reporting.paper_figures import instances
    from acopfbench.reporting.paper_report import job_runs, load_runs
    uri, _ = store
    lb = leaderboard.build(job_runs(uri, "acopfbench"), lambda r: instances(r, uri), "cmd", n_boot=100)
    runs, _ = leaderboard.one_configuration(load_runs(uri, "acopfbench"))
    ref = aggregate(runs, lambda r: instances(r, uri), metrics=leaderboard.BASE_METRICS, n_boot=100)
    assert len(leaderboard.BASE_METRICS) == 5 and "convergence_rate_lo" in lb.points  # no n_optima in this store
    cols = [c for m in leaderboard.BASE_METRICS for c in (m, f"{m}_lo", f"{m}_hi")]
    pd.testing.assert_frame_equal(lb.points[["case", "method", *cols]].reset_index(drop=True),
                                  ref[["case", "method", *cols]].reset_index(drop=True))
