"""Tests of acopfbench/reporting/paper_report.py: figures, CSVs and REPORT.md from the tracked 4-job sweep of
tests/test_tracking.py (run once per session), the 2-bus geometry of the paper's section IV
checked against an independent root finding and minimisation, and the report CLI."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from omegaconf import OmegaConf
from scipy.optimize import brentq, minimize_scalar

from acopfbench.core.errors import ReportError
from acopfbench.reporting import paper_report as report
from acopfbench.reporting.paper_report import generate
from acopfbench.reporting.paper_figures import TwoBus, fig_2bus

from tests.conftest import mlflow_store
from tests.test_tracking import four_job_sweep  # noqa: F401  (the shared, session-cached sweep)

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def generated(four_job_sweep, tmp_path_factory):  # noqa: F811
    sweep, uri, _ = four_job_sweep
    out = tmp_path_factory.mktemp("report")
    return generate(uri, "acopfbench", out), out, uri, sweep


@pytest.mark.slow  # reads the 4-job CLI sweep (35 s to build): in make test-slow, so that make test stays under 3 min
def test_figures_and_their_data_are_written(generated):
    res, out, _, _ = generated
    for stem in ("fig_22bus_cost_ratio", "fig_2bus_geometry"):
        assert (out / f"{stem}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (out / f"{stem}.pdf").read_bytes()[:5] == b"%PDF-"
        assert (out / f"{stem}.csv").stat().st_size > 0
    assert res["runs"] == 4
    assert set(res["figures"]) == {"fig_22bus_cost_ratio.png", "fig_2bus_geometry.png",
                                   "fig_39bus_ipopt_time.png", "fig_118bus_cost_ratio.png"}
    # no 39- or 118-bus runs in the sweep: those figures say so, and their CSVs hold no data
    for stem in ("fig_39bus_ipopt_time", "fig_118bus_cost_ratio"):
        assert (out / f"{stem}.png").exists()
        assert (out / f"{stem}.csv").read_text().strip() == ""
    assert len(pd.read_csv(out / "fig_22bus_cost_ratio.csv")) == 4


@pytest.mark.slow  # reads the 4-job CLI sweep (35 s to build): in make test-slow, so that make test stays under 3 min
def test_cost_ratio_csv_holds_the_tracked_numbers(generated):
    _, out, uri, sweep = generated
    data = pd.read_csv(out / "fig_22bus_cost_ratio.csv")
    assert sorted(zip(data.method, data.local_frac)) == [("baker2020", 0.0), ("baker2020", 1.0),
                                                        ("lagrangian", 0.0), ("lagrangian", 1.0)]
    on_disk = {}
    for job in (d for d in sweep.iterdir() if (d / "metrics.json").exists()):
        cfg = OmegaConf.load(job / "config.yaml")
        on_disk[(cfg.method.name, float(cfg.local_frac))] = json.loads((job / "metrics.json").read_text())
    assert len(on_disk) == 4
    for r in data.itertuples():
        assert r.cost_ratio_mean == pytest.approx(on_disk[(r.method, r.local_frac)]["cost_ratio_mean"], rel=1e-12)
    lag = data[data.method == "lagrangian"]
    assert (lag.cost_ratio_mean <= 1.001).all()
    baker = data[data.method == "baker2020"].set_index("local_frac")
    assert baker.loc[1.0, "cost_ratio_mean"] >= 1.2
    assert np.isfinite(baker.pf_cost_ratio_mean).all()


@pytest.mark.slow  # reads the 4-job CLI sweep (35 s to build): in make test-slow, so that make test stays under 3 min
def test_report_md_has_a_row_per_run(generated):
    res, out, _, _ = generated
    text = Path(res["report"]).read_text()
    assert Path(res["report"]) == out / "REPORT.md"
    rows = [line for line in text.splitlines() if line.startswith("| case22loop |")]
    assert len(rows) == 4
    cells = {(c[2].strip(), c[3].strip()): c for c in (r.split("|") for r in rows)}
    assert set(cells) == {(m, lf) for m in ("baker2020", "lagrangian") for lf in ("0.00", "1.00")}
    assert cells[("lagrangian", "1.00")][4].strip() == "1.0000"
    assert float(cells[("baker2020", "1.00")][4]) >= 1.2
    assert "![fig_22bus_cost_ratio.png](fig_22bus_cost_ratio.png)" in text
    assert "## 2-bus geometry (section IV)" in text
    assert (out / "runs.csv").exists() and len(pd.read_csv(out / "runs.csv")) == 4


@pytest.mark.slow  # reads the 4-job CLI sweep (35 s to build): in make test-slow, so that make test stays under 3 min
def test_report_of_one_sweep(generated, tmp_path):
    _, _, uri, sweep = generated
    parent = (sweep / "mlflow_parent_run_id").read_text().strip()
    assert generate(uri, "acopfbench", tmp_path / "a", sweep=parent)["runs"] == 4
    assert generate(uri, "acopfbench", tmp_path / "b", sweep=parent[:8])["runs"] == 4
    with pytest.raises(ReportError, match="no sweep run"):
        generate(uri, "acopfbench", tmp_path / "c", sweep="no-such-sweep")


@pytest.mark.slow  # reads the 4-job CLI sweep (35 s to build): in make test-slow, so that make test stays under 3 min
def test_report_of_a_missing_experiment_says_so(generated, tmp_path):
    _, _, uri, _ = generated
    with pytest.raises(ReportError, match="no MLflow experiment 'nope'"):
        generate(uri, "nope", tmp_path)


# ------------------------------------------------------------------------------------------------
# the 2-bus geometry (section IV)
# ------------------------------------------------------------------------------------------------

def _roots_of_h(tb: TwoBus) -> list[float]:
    """Independent: the zeros of the balance h(theta) on (-pi, pi] by bracketing and Brent."""
    th = np.linspace(-np.pi, np.pi, 20001)
    h = tb.h(th)
    idx = np.flatnonzero(np.sign(h[:-1]) != np.sign(h[1:]))
    return [brentq(tb.h, th[i], th[i + 1], xtol=1e-14) for i in idx]


def test_two_bus_solutions_are_the_balance_roots_with_stationary_multipliers():
    tb = TwoBus()
    sols = tb.solutions()
    assert len(sols) == 2
    (fg, thg, mug), (fl, thl, mul) = sols
    np.testing.assert_allclose(sorted([thg, thl]), _roots_of_h(tb), atol=1e-10)
    assert fg < fl
    assert fl / fg > 1.5  # the strictly local solution is much dearer
    np.testing.assert_allclose([tb.cost(thg), tb.cost(thl)], [fg, fl], rtol=1e-12)
    # each solution is a stationary point of L_mu at its own multiplier (central differences)
    eps = 1e-6
    for th, mu in ((thg, mug), (thl, mul)):
        grad = (tb.L_mu(th + eps, mu) - tb.L_mu(th - eps, mu)) / (2 * eps)
        assert abs(grad) < 1e-6
    assert mug != pytest.approx(mul, rel=1e-3)


def _argmin(f) -> float:
    """Independent: global minimiser on [-pi, pi] by a dense grid, refined by a bounded search."""
    th = np.linspace(-np.pi, np.pi, 4001)
    i = int(np.argmin(f(th)))
    lo, hi = th[max(i - 1, 0)], th[min(i + 1, len(th) - 1)]
    return float(minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": 1e-12}).x)


def test_lagrangian_at_the_local_multiplier_points_to_the_global_solution():
    """Section IV: minimising L_mu at the strictly local solution's multiplier lands near the
    global solution, not near the local one, although the local one is stationary for it."""
    tb = TwoBus()
    (_, thg, mug), (_, thl, mul) = tb.solutions()
    star = _argmin(lambda t: tb.L_mu(t, mul))
    assert abs(star - thg) < abs(star - thl)
    assert abs(star - thg) < 0.1 and abs(star - thl) > 1.0
    assert tb.L_mu(star, mul) < tb.L_mu(thl, mul) - 1.0  # the local point is no minimiser of L_mu
    # at the global multiplier the minimiser is the global solution itself
    assert _argmin(lambda t: tb.L_mu(t, mug)) == pytest.approx(thg, abs=1e-3)


@pytest.mark.slow  # reads the 4-job CLI sweep (35 s to build): in make test-slow, so that make test stays under 3 min
def test_geometry_figure_data_are_the_curves(generated):
    _, out, _, _ = generated
    tb = TwoBus()
    (_, thg, mug), (_, thl, mul) = tb.solutions()
    data = pd.read_csv(out / "fig_2bus_geometry.csv")
    th = data.theta.to_numpy()
    assert th[0] == pytest.approx(-np.pi) and th[-1] == pytest.approx(np.pi) and len(th) == 2001
    np.testing.assert_allclose(data.L_rho, tb.cost(th) + tb.h(th) ** 2, rtol=1e-12)
    np.testing.assert_allclose(data.L_mu_local, tb.cost(th) + mul * tb.h(th), rtol=1e-12)
    np.testing.assert_allclose(data.L_mu_global, tb.cost(th) + mug * tb.h(th), rtol=1e-12)
    star_curve = th[np.argmin(data.L_mu_local.to_numpy())]
    assert abs(star_curve - thg) < abs(star_curve - thl)
    assert star_curve == pytest.approx(_argmin(lambda t: tb.L_mu(t, mul)), abs=2 * (th[1] - th[0]))


def test_fig_2bus_info_matches(tmp_path):
    files, info = fig_2bus(tmp_path)
    assert files == ["fig_2bus_geometry.png", "fig_2bus_geometry.pdf", "fig_2bus_geometry.csv"]
    tb = TwoBus()
    (_, thg, mug), (_, thl, mul) = tb.solutions()
    assert (info["theta_global"], info["theta_local"]) == (thg, thl)
    assert abs(info["argmin_L_mu_local"] - thg) < abs(info["argmin_L_mu_local"] - thl)


# ------------------------------------------------------------------------------------------------
# the CLI
# ------------------------------------------------------------------------------------------------

@pytest.mark.slow  # an end-to-end run of 6-17 s: in make test-slow, so that make test stays under 3 min
def test_report_cli(generated, tmp_path):
    _, _, uri, _ = generated
    out_dir = tmp_path / "cli-report"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    res = subprocess.run([sys.executable, "-m", "acopfbench.report", f"tracking.uri={uri}",
                          f"report.out_dir={out_dir}", f"hydra.run.dir={tmp_path / 'hydra'}"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=180)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "4 runs" in res.stdout
    assert (out_dir / "REPORT.md").exists()
    for stem in ("fig_22bus_cost_ratio", "fig_2bus_geometry"):
        for ext in ("png", "pdf", "csv"):
            assert (out_dir / f"{stem}.{ext}").exists()
    assert not (tmp_path / "runs").exists() and not (tmp_path / "reports").exists()


@pytest.mark.slow  # 3 s, a subprocess: in make test-slow (make test under 3 minutes on a 2.0 GHz machine)
def test_report_cli_rejects_a_typo(tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    res = subprocess.run([sys.executable, "-m", "acopfbench.report", "report.outdir=x"], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode != 0 and "report.outdir" in res.stderr
    assert not any(tmp_path.iterdir())


def test_report_cli_on_an_empty_file_exits_2_and_leaves_it_empty(tmp_path):
    """A 0-byte file named as the store: MLflow wrote its schema into it; the report opens stores
    read-only and refuses it in one line, and the file stays 0 bytes (no report folder either)."""
    db = tmp_path / "mlflow.db"
    db.touch()
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    res = subprocess.run([sys.executable, "-m", "acopfbench.report", f"tracking.uri=sqlite:///{db}",
                          f"report.out_dir={tmp_path / 'out'}", f"hydra.run.dir={tmp_path / 'hydra'}"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res.stderr[-3000:]
    assert res.stderr.strip().splitlines() == [
        f"acopfbench-report: error: the MLflow store {db} is an empty file (0 bytes), not an MLflow store; the "
        "report reads a store and never creates one: name the store the runs wrote"]
    assert db.stat().st_size == 0
    assert not (tmp_path / "out").exists() and not (tmp_path / "mlflow.db.lock").exists()


def _bad_store(kind: str, path: Path, template: Path) -> None:
    """Make ``path`` the bad store ``kind`` (from a copy of an empty MLflow store ``template``)."""
    import sqlite3
    good = template.read_bytes()
    if kind == "folder":
        path.mkdir()
    elif kind == "text":
        path.write_text("not a database\n" * 20)
    elif kind in ("foreign", "no-tables"):
        con = sqlite3.connect(path)
        con.execute("CREATE TABLE samples (x REAL)")
        if kind == "no-tables":
            con.execute("DROP TABLE samples")
        con.commit()
        con.close()
    elif kind == "truncated":
        path.write_bytes(good[: len(good) // 2])
    elif kind == "corrupt":  # pages 2-20 overwritten: the header and sqlite_master's first page intact
        path.write_bytes(good[:4096] + bytes(range(256)) * 16 * 19 + good[4096 * 20:])
    elif kind == "no-default-experiment":  # MLflow would create experiment 0 on opening it
        path.write_bytes(good)
        con = sqlite3.connect(path)
        con.execute("PRAGMA foreign_keys = OFF")
        con.execute("DELETE FROM experiment_tags WHERE experiment_id = 0")
        con.execute("DELETE FROM experiments WHERE experiment_id = 0")
        con.commit()
        con.close()


BAD_STORES = {"folder": "is a folder, not a sqlite file",
              "text": "is not a sqlite database (it does not start with sqlite's header",
              "foreign": "is a sqlite database but not an MLflow store (no table alembic_version, experiments, runs; "
                         "it holds samples)",
              "no-tables": "is a sqlite database but not an MLflow store (no table alembic_version, experiments, runs; "
                           "it holds no table)",
              "truncated": "is truncated: its header gives",
              "corrupt": "is a damaged sqlite database (sqlite's quick_check:",
              "no-default-experiment": "has no Default experiment (id 0), which MLflow would create"}


@pytest.mark.parametrize("kind", sorted(BAD_STORES))
def test_report_refuses_a_bad_store_at_once_and_writes_nothing(kind, tmp_path_factory, tmp_path):
    """A folder (MLflow retried it for about 106 s), a file that is not sqlite, another program's
    database, a truncated or damaged store (a traceback), one MLflow would change on opening: one
    :class:`TrackingStoreError` naming the file, in well under a second, the file's bytes unchanged."""
    import hashlib
    import time

    from acopfbench.core.errors import InputError, TrackingStoreError
    template = Path(mlflow_store(tmp_path_factory, tmp_path / "template.db")[len("sqlite:///"):])
    db = tmp_path / "mlflow.db"
    _bad_store(kind, db, template)
    before = hashlib.sha256(db.read_bytes()).hexdigest() if db.is_file() else None
    t0 = time.perf_counter()
    with pytest.raises(TrackingStoreError) as ei:
        generate(f"sqlite:///{db}", "acopfbench", tmp_path / "out", log_to_parent=False)
    assert time.perf_counter() - t0 < 2
    assert isinstance(ei.value, InputError)
    assert str(ei.value).startswith(f"the MLflow store {db} ") and BAD_STORES[kind] in str(ei.value)
    assert "\n" not in str(ei.value)
    if before is not None:
        assert hashlib.sha256(db.read_bytes()).hexdigest() == before
    else:
        assert not any(db.iterdir())
    assert not (tmp_path / "out").exists()


def test_report_of_a_server_that_is_down_says_so_at_once(tmp_path):
    """No server at the URI: one probe, one line, in seconds (MLflow's own HTTP retries take minutes)."""
    import time

    from acopfbench.core.errors import TrackingStoreError
    t0 = time.perf_counter()
    with pytest.raises(TrackingStoreError, match=r"no MLflow tracking server answers at http://127\.0\.0\.1:9 "):
        generate("http://127.0.0.1:9", "acopfbench", tmp_path / "out")
    assert time.perf_counter() - t0 < 6


@pytest.mark.slow  # the synthetic 14-run sweep (10 s to build) and a full report with its figures (13 s)
def test_report_leaves_the_store_unchanged(seeded_sweep, tmp_path):
    """The report reads the store and logs its files to the sweep's parent run as artifacts: the
    store's database is byte for byte what it was."""
    import hashlib
    from mlflow.tracking import MlflowClient
    uri, parent, _ = seeded_sweep
    db = Path(uri[len("sqlite:///"):])
    before = hashlib.sha256(db.read_bytes()).hexdigest()
    res = generate(uri, "acopfbench", tmp_path / "out", sweep=parent, n_boot=20)
    assert res["runs"] == 14 and res["logged_to"] == [parent]
    assert hashlib.sha256(db.read_bytes()).hexdigest() == before
    assert "report/REPORT.md" in {a.path for a in MlflowClient(tracking_uri=uri).list_artifacts(parent, "report")}


@pytest.mark.slow  # reads the 4-job CLI sweep (35 s to build): in make test-slow, so that make test stays under 3 min
def test_report_of_a_sweep_is_logged_to_its_parent_run(generated, tmp_path):
    from mlflow.tracking import MlflowClient
    _, _, uri, sweep = generated
    parent = (sweep / "mlflow_parent_run_id").read_text().strip()
    res = generate(uri, "acopfbench", tmp_path / "logged", sweep=parent)
    assert res["logged_to"] == [parent]
    arts = {a.path for a in MlflowClient(tracking_uri=uri).list_artifacts(parent, "report")}
    for name in ("REPORT.md", "fig_22bus_cost_ratio.png", "fig_22bus_cost_ratio.csv", "fig_2bus_geometry.pdf"):
        assert f"report/{name}" in arts
    assert generate(uri, "acopfbench", tmp_path / "all")["logged_to"] == []  # no sweep named: no parent


# ------------------------------------------------------------------------------------------------
# a sweep over seeds, partly finished: synthetic tracked runs
# ------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def seeded_sweep(tmp_path_factory):
    """A tracked sweep parent with children over seeds: 22-bus lagrangian at local_frac 0 and 1
    (3 seeds), baker2020 at 1 (3 seeds) and 0 (1 seed: a point not yet repeated), 39-bus
    lagrangian and lagrangian_relabel (2 seeds); each child with its instances on disk."""
    from mlflow.tracking import MlflowClient

    from acopfbench.bench import metrics

    from tests.test_intervals import acopf_instances, pf_instances
    root = tmp_path_factory.mktemp("seeded")
    uri = mlflow_store(tmp_path_factory, root / "mlflow.db")
    client = MlflowClient(tracking_uri=uri)
    exp = client.create_experiment("acopfbench", artifact_location=str(root / "artifacts"))
    parent = client.create_run(exp, tags={"acopfbench.kind": "sweep"}, run_name="sweep grid")
    rng = np.random.default_rng(0)
    points = {("22", "lagrangian", 0.0): [0, 1, 2], ("22", "lagrangian", 1.0): [0, 1, 2],
              ("22", "baker2020", 1.0): [0, 1, 2], ("22", "baker2020", 0.0): [0],
              ("39", "lagrangian", 0.0): [0, 1], ("39", "lagrangian_relabel", 0.0): [0, 1]}
    logged = {}
    for (case, method, lf), seeds in points.items():
        for s in seeds:
            df = pf_instances(60, rng) if method == "baker2020" else acopf_instances(60, rng, p_fail=0.02)
            if method == "baker2020" and lf == 1.0:
                df["predicted_cost"] = df.f_global * (1.3 + 0.01 * s)
            m = metrics.compute(df, "power_flow" if method == "baker2020" else "acopf")
            d = root / "runs" / f"{case}-{method}-{lf}-{s}"
            d.mkdir(parents=True)
            df.to_parquet(d / "instances.parquet")
            r = client.create_run(exp, tags={"mlflow.parentRunId": parent.info.run_id, "run_dir": str(d)})
            for k, v in {"case": case, "method": method, "local_frac": lf, "seed": s}.items():
                client.log_param(r.info.run_id, k, v)
            for k, v in m.items():
                if not isinstance(v, str) and np.isfinite(v):
                    client.log_metric(r.info.run_id, k, float(v))
            client.set_terminated(r.info.run_id)
            logged[(case, method, lf, s)] = m
    client.set_terminated(parent.info.run_id)
    return uri, parent.info.run_id, logged


def test_report_over_seeds_gives_means_intervals_and_n(seeded_sweep, tmp_path):
    uri, parent, logged = seeded_sweep
    res = generate(uri, "acopfbench", tmp_path, sweep=parent[:8], n_boot=200, log_to_parent=False)
    assert res["runs"] == 14 and res["points"] == 6 and res["seeds_per_point"] == {3: 3, 1: 1, 2: 2}
    pts = pd.read_csv(tmp_path / "points.csv").set_index(["case", "method", "local_frac"])
    lag = pts.loc[("case22loop", "lagrangian", 1.0)]
    want = np.mean([logged[("22", "lagrangian", 1.0, s)]["global_rate"] for s in range(3)])
    assert lag.global_rate == pytest.approx(want, rel=1e-12)
    assert lag.global_rate_lo <= lag.global_rate <= lag.global_rate_hi and lag.n_seeds == 3
    text = (tmp_path / "REPORT.md").read_text()
    rows = {tuple(c.strip() for c in line.split("|")[2:4]): line.split("|")
            for line in text.splitlines() if line.startswith("| case22loop |")}
    assert len(rows) == 4
    assert "[" in rows[("lagrangian", "1.00")][4] and rows[("lagrangian", "1.00")][-2].strip() == "3"
    one = rows[("baker2020", "0.00")]
    assert "[" not in one[4] and one[-2].strip() == "1"  # one seed: the run's number alone
    assert float(one[4]) == pytest.approx(logged[("22", "baker2020", 0.0, 0)]["cost_ratio_mean"], abs=5e-5)
    assert "## Claims with their intervals" in text
    assert "22-bus: the baseline's cost rises with the local fraction" in text
    assert "118-bus: Algorithm 1 at the global for local fractions 0.5, 0.75, 1** (paper" in text
    assert "not in this selection" in text
    fig = pd.read_csv(tmp_path / "fig_22bus_cost_ratio.csv")
    assert {"cost_ratio_mean_lo", "cost_ratio_mean_hi", "n_seeds"} <= set(fig.columns)
    bars = pd.read_csv(tmp_path / "fig_39bus_ipopt_time_means.csv")
    assert list(bars.n_seeds) == [2, 2, 2, 2]
    assert (bars.time_mean_ms_lo <= bars.time_mean_ms).all() and (bars.time_mean_ms <= bars.time_mean_ms_hi).all()
    inst = pd.read_csv(tmp_path / "fig_39bus_ipopt_time.csv")
    assert sorted(inst.seed.unique()) == [0, 1] and len(inst) == 4 * 60


def test_report_sections_can_be_extended(seeded_sweep, tmp_path):
    uri, parent, _ = seeded_sweep
    calls = []

    def atlas(ctx):
        calls.append(len(ctx.points))
        return ["## Atlas", "", "one more section", ""]

    generate(uri, "acopfbench", tmp_path, sweep=parent, n_boot=50, log_to_parent=False,
             sections=[*report.SECTIONS, atlas])
    text = (tmp_path / "REPORT.md").read_text()
    assert calls == [6] and text.index("## Our numbers") < text.index("## Atlas")


def test_main_job_passes_only_a_run_id_to_the_report(tmp_path, monkeypatch, capsys):
    """``make run`` reads the sweep's parent run id from its folder and hands it to the report: a
    file holding anything else stops it (exit 2) before the report is called."""
    from acopfbench.app import main_job
    calls = []

    def call(cmd, env=None):
        calls.append(cmd)
        for a in cmd:  # the sweep: it leaves its parent run id in its folder
            if a.startswith("hydra.sweep.dir="):
                sweep = Path(a.split("=", 1)[1])
                sweep.mkdir(parents=True)
                (sweep / "mlflow_parent_run_id").write_text(parent)
        return 0
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(main_job.subprocess, "call", call)
    parent = "--output=x hydra.run.dir=/"
    assert main_job.main([]) == 2 and len(calls) == 1
    assert "not an MLflow run id" in capsys.readouterr().err
    calls.clear()
    parent = "0123456789abcdef0123456789abcdef"
    monkeypatch.setattr(main_job.time, "strftime", lambda fmt: "second")
    assert main_job.main([]) == 0 and len(calls) == 2
    assert calls[1][-1] == f"report.sweep={parent}"
