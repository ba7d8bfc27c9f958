"""Tests of acopfbench/reporting/atlas_table.py and atlas_runs.py: the ``experiment=atlas`` grid as Hydra composes
it (every network, method and local fraction the issue names, no machine's path), and the report
written from synthetic runs (tables, failures, figure, the kept hand-written findings)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from omegaconf import OmegaConf

from acopfbench.reporting import atlas_inputs as ar
from acopfbench.reporting.paper_report import method_label
from acopfbench.app.atlas import parse_args
from acopfbench.reporting.run_reader import latest
from acopfbench.reporting import atlas_table as atlas
from acopfbench.core.errors import ConfigError

from tests.test_grid_sweeper import CONF_DIR, compose_sweep

TRAINED = ("lagrangian", "lagrangian[diffbound]", "baker2020", "regression", "lagrangian_relabel")
# the issue's table (eleven archive networks) and the bundled case39, written out independently
ISSUE_NETWORKS = {"WB2", "WB3", "WB5", "LMBM3", "case22loop", "case30loopmod", "WB5mod", "case9mod", "case39mod1",
                  "case39mod2", "case118mod", "case39"}
# issue 19: the networks as the archive's table describes them where the file differs (file + modifications)
ARCHIVE_AS_DESCRIBED = {"WB5+vm0.9_1.1": ("WB5", [{"vm": [0.9, 1.1]}], "WB5mod"),
                        "case9mod+qmin-3": ("case9mod", [{"qmin": -3}], "case9mod"),
                        "case39mod1+load0.9": ("case39mod1", [{"load": 0.9}], "case39mod1")}


def atlas_grid() -> list[dict]:
    """The atlas's grid points as the composed config resolves them."""
    from hydra import compose, initialize_config_dir
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return OmegaConf.to_container(compose("config", overrides=["experiment=atlas"]).grid, resolve=True)


def _label(point: dict) -> str:
    return method_label({"method": point["method"], "method.variant": point.get("method.variant")})


def test_atlas_grid_holds_every_network_method_and_fraction(monkeypatch):
    # the grid as committed: $ACOPFBENCH_CASES unset, so that the paths are the config's default
    # (relative; test_cases_dir_follows_the_environment checks the variable)
    monkeypatch.delenv("ACOPFBENCH_CASES", raising=False)
    grid = atlas_grid()
    seen = {(ar.network_name(p["case"], p.get("modify")), _label(p), float(p["local_frac"])) for p in grid}
    networks = ISSUE_NETWORKS | set(ARCHIVE_AS_DESCRIBED)
    want = {(n, m, 0.0) for n in networks for m in ("flat", "random") + TRAINED}
    want |= {(n, m, 1.0) for n in networks - {"case39"} for m in TRAINED}
    assert seen == want
    assert len(grid) == len(want) == 175
    assert set(ar.ARCHIVE) == set(ar.NETWORKS) == networks
    for p in grid:
        assert not str(p["case"]).startswith("/"), p  # no machine's absolute path
        assert p["case"] in ("22", "39", "118") or p["case"].endswith(f"bukhsh/{ar.network_name(p['case'])}.m")
        name = ar.network_name(p["case"], p.get("modify"))
        if name in ARCHIVE_AS_DESCRIBED:
            file, mods, row = ARCHIVE_AS_DESCRIBED[name]
            assert (ar.network_name(p["case"]), p["modify"]) == (file, mods)
            assert ar.ARCHIVE[name] == ar.ARCHIVE[row] and "archive" in ar.AS_DESCRIBED[name]
        assert "method.output_map" not in p  # baker2020: the default mapping (labels)


@pytest.mark.slow  # an end-to-end run of 6-17 s: in make test-slow, so that make test stays under 3 min
def test_atlas_jobs_run_the_settings_of_their_points(tmp_path):
    grid = atlas_grid()
    picks = [0, 3, 4, len(grid) - 1]  # WB2 flat, WB2 lagrangian[diffbound], WB2 baker2020, case118mod relabel lf1
    jobs = compose_sweep(tmp_path, ["experiment=atlas", f"grid_point={','.join(map(str, picks))}"])
    assert len(jobs) == len(picks)
    for job, k in zip(jobs, picks):
        cfg = OmegaConf.load(job / ".hydra" / "config.yaml")
        p = grid[k]
        assert (cfg.case, cfg.method.name, cfg.local_frac) == (p["case"], p["method"], p["local_frac"])
        assert cfg.method.get("variant") == p.get("method.variant", cfg.method.get("variant"))
        assert cfg.data.n_samples == 300 and list(cfg.solver.baselines) == ["flat"]
        assert cfg.model.max_epochs == 200 and not cfg.data.certificate
    assert OmegaConf.load(jobs[1] / ".hydra" / "config.yaml").method.variant == "diffbound"
    assert OmegaConf.load(jobs[2] / ".hydra" / "config.yaml").method.output_map == "labels"


@pytest.mark.slow  # 5 s: in make test-slow (make test under 3 minutes on a 2.0 GHz machine)
def test_cases_dir_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("ACOPFBENCH_CASES", "/elsewhere/cases")
    jobs = compose_sweep(tmp_path, ["experiment=atlas", "grid_point=0"])
    cfg = OmegaConf.load(jobs[0] / ".hydra" / "config.yaml")
    assert cfg.case == "/elsewhere/cases/bukhsh/WB2.m"


def test_archive_counts_are_the_issues():
    got = {n: (e.n_optima, e.spread_pct) for n, e in ar.ARCHIVE.items()}
    assert got["WB5mod"] == (3, 117.32) and got["case9mod"] == (4, 50.80)
    assert got["case39mod1"] == (2, 115.48) and got["case39mod2"] == (16, 0.53)
    assert got["case118mod"] == (3, 50.97) and got["LMBM3"][0] == 5 and got["case30loopmod"][0] == 3
    assert sum(e.n_optima for n, e in ar.ARCHIVE.items()
               if n != "case39" and n not in ar.ARCHIVE_VARIANTS) == 44  # "the archive's 44 optima"


def test_parse_args_names_a_bad_key():
    cfg = parse_args(["report.sweep=abc", "certify=false", "report.out_dir=x"])
    assert cfg.report.sweep == "abc" and cfg.certify is False and cfg.report.out_dir == "x"
    with pytest.raises(ConfigError, match="reprt"):
        parse_args(["reprt.sweep=1"])
    with pytest.raises(ConfigError, match="key=value"):
        parse_args(["certify"])


def _dataset(tmp_path: Path, name: str, objectives: list[float]) -> Path:
    ds = tmp_path / "datasets" / name
    ds.mkdir(parents=True)
    (ds / "branches.json").write_text(json.dumps({
        "starts": 43, "converged": 36, "time_s": 1.3,
        "branches": [{"index": i, "objective": o, "found_by": "flat"} for i, o in enumerate(objectives)]}))
    return ds


def _run(tmp_path, k, network, case, method, lf, status="FINISHED", ds=None, error="", **metrics):
    rd = tmp_path / "runs" / str(k)
    rd.mkdir(parents=True)
    if ds is not None:
        (rd / "context.json").write_text(json.dumps({"dataset_path": str(ds)}))
    return {"run_id": f"r{k}", "start_time": k, "status": status, "network": network, "case": case, "method": method,
            "local_frac": lf, "seed": "0", "n_samples": "300", "error": error, "commit": "0123456789abcdef",
            "dirty": "False", "run_dir": str(rd), "parent": "p1", **metrics}


def synthetic_runs(tmp_path) -> pd.DataFrame:
    ds = _dataset(tmp_path, "case22loop-x", [4538.80093, 5929.14142])
    ok = dict(global_rate=1.0, cost_ratio_mean=1.0, convergence_rate=1.0, flat_global_rate=1.0, n_test=30, n_train=270)
    rows = [_run(tmp_path, 0, "case22loop", "22", "flat", 0.0, ds=ds, **ok),
            _run(tmp_path, 1, "case22loop", "22", "lagrangian", 0.0, ds=ds, **ok),
            _run(tmp_path, 2, "case22loop", "22", "lagrangian", 1.0, ds=ds,
                 **{**ok, "global_rate": 0.25, "cost_ratio_mean": 1.2297, "convergence_rate": 1.0}),
            _run(tmp_path, 3, "case22loop", "22", "baker2020", 0.0, ds=ds,
                 **{**ok, "global_rate": 0.1, "cost_ratio_mean": 1.0002, "convergence_rate": 0.97,
                    "flat_global_rate": np.nan, "pf_cost_ratio_mean": 1.0001}),
            _run(tmp_path, 4, "case22loop", "22", "lagrangian_relabel", 0.0, ds=ds,
                 **{**ok, "ipopt_time_median_s": 0.004, "flat_ipopt_time_median_s": 0.010,
                    "speedup_vs_flat_median": 2.5, "ipopt_iter_median": 5, "flat_ipopt_iter_median": 19}),
            _run(tmp_path, 5, "case22loop", "22", "lagrangian_relabel", 1.0, status="FAILED",
                 error="DatasetError: case22loop: only 0 of 270 training samples have a strictly local solution")]
    return latest(rows, ar.ATLAS_KEYS)


def test_report_from_synthetic_runs(tmp_path):
    runs = synthetic_runs(tmp_path)
    out = tmp_path / "reports"
    out.mkdir()
    (out / "ATLAS.md").write_text("old\n" + atlas.KEEP_MARK + "\nhand-written: why lagrangian fails\n")
    cfg = parse_args([f"report.out_dir={out}", "certify=false"])
    path = atlas.generate(cfg, runs=runs)
    text = path.read_text()
    assert "| case22loop | the file's (the archive's words agree) | 22 | 2 / 2 | 30.63 / 30.63 | not computed | not run | 1.000 | 43, 36, 1.3 | - | 4538.80, 5929.14 | 0123456 |" in text
    assert "| network | flat | lagrangian | baker2020 | lagrangian_relabel |" in text  # methods that ran
    assert "| case22loop | 1.00 | 1.00 / 0.25 | 0.10 / - | 1.00 / **DatasetError** |" in text
    assert "| case22loop | 0 | 4.0 | 10.0 | 2.50 | 5 / 19 | 1.00 |" in text
    fails = [ln for ln in text.splitlines() if ln.startswith("- case22loop")]
    assert len(fails) == 2  # baker2020 at 0.97 power flows and 1.0002 passes; lagrangian lf1 and the failed job
    assert "lagrangian local_frac=1: global rate 0.250, convergence 1.000, cost ratio 1.2297" in fails[0]
    assert "lagrangian_relabel local_frac=1: FAILED: DatasetError: case22loop: only 0 of 270" in fails[1]
    assert text.count(atlas.KEEP_MARK) == 1 and text.endswith("hand-written: why lagrangian fails\n")
    assert not text.startswith("old")
    fig = pd.read_csv(out / f"{atlas.FIGURE}.csv")
    for ext in ("png", "pdf"):
        assert (out / f"{atlas.FIGURE}.{ext}").stat().st_size > 1000
    row = fig[(fig.method == "lagrangian") & (fig.local_frac == 1.0)].iloc[0]
    assert row.global_rate == pytest.approx(0.25, abs=1e-12)
    failed = fig[(fig.method == "lagrangian_relabel") & (fig.local_frac == 1.0)].iloc[0]
    assert failed.status == "FAILED" and np.isnan(failed.global_rate)
    # flat does not train: its one run appears in both panels
    assert len(fig[fig.method == "flat"]) == 2


def test_latest_run_replaces_an_earlier_one(tmp_path):
    a = _run(tmp_path, 0, "WB2", "x/WB2.m", "lagrangian", 1.0, status="FAILED", error="DatasetError: none")
    b = _run(tmp_path, 1, "WB2", "x/WB2.m", "lagrangian", 1.0, global_rate=1.0)
    df = latest([b, a], ar.ATLAS_KEYS)
    assert len(df) == 1 and df.iloc[0].status == "FINISHED"
    assert ar.metric(df, "lagrangian", 1.0, "global_rate") == 1.0
    assert np.isnan(ar.metric(df, "lagrangian", 0.0, "global_rate"))


def test_discovery_record_reads_the_dataset_of_a_finished_run(tmp_path):
    runs = synthetic_runs(tmp_path)
    d = ar.discovery_record(runs)
    assert d.n_optima == 2 and d.spread_pct == pytest.approx(30.6323, abs=1e-3)
    assert ar.discovery_record(runs[runs.status == "FAILED"], cache_dir=tmp_path / "none") is None
    # every job failed (a DatasetError): the network's dataset folder in the cache
    d = ar.discovery_record(runs[runs.status == "FAILED"], cache_dir=tmp_path / "datasets")
    assert d.n_optima == 2 and d.dataset_path.endswith("case22loop-x")


def test_certify_nominal_case22loop_by_soc():
    c = ar.certify_nominal("22", 4538.80093)
    assert c.certified and c.kind == "soc"
    assert 0 <= c.gap <= 1e-4  # RESULTS_certificate.md: 2.66e-10 with the exact label


def test_a_runs_network_name_carries_its_modifications_as_mlflow_logs_them():
    """The ``modify`` param as a run logs it (JSON) names the archive variant; none, or an empty list, the file."""
    assert ar.network_name("../shared/cases/bukhsh/WB5.m", '[{"vm": [0.9, 1.1]}]') == "WB5+vm0.9_1.1"
    assert ar.network_name("../shared/cases/bukhsh/case9mod.m", '[{"qmin": -3}]') == "case9mod+qmin-3"
    assert ar.network_name("../shared/cases/bukhsh/case39mod1.m", '[{"load": 0.9}]') == "case39mod1+load0.9"
    assert ar.network_name("22", "[]") == ar.network_name("22") == "case22loop"


def test_the_global_solvers_records_are_read_by_network(tmp_path):
    """The atlas's global-solver column reads ``benchmarks/RESULTS_global.json`` (bench_global.py's records)."""
    g = ar.global_result("case9mod")
    assert g is not None and g["proved"] is False and g["lower_bound"] < g["best"]  # SCIP left the gap open
    f = tmp_path / "g.json"
    f.write_text(json.dumps({"WB2": {"proved": True, "lower_bound": 877.78, "gap": 0.0}}))
    assert ar.global_result("WB2", f)["proved"] and ar.global_result("WB3", f) is None
    assert ar.global_result("WB2", tmp_path / "absent.json") is None


# ------------------------------------------------------------------------------------------------
# a value read from the store never reaches git as an option (issue 26)
# ------------------------------------------------------------------------------------------------

def _atlas_store(tmp_path_factory, root: Path, commit: str) -> str:
    """An MLflow store holding one ``experiment=atlas`` sweep with one FINISHED job (case22loop
    flat) whose ``mlflow.source.git.commit`` tag is ``commit``."""
    from mlflow.tracking import MlflowClient

    from tests.conftest import mlflow_store
    uri = mlflow_store(tmp_path_factory, root / "mlflow.db")
    client = MlflowClient(tracking_uri=uri)
    exp = client.create_experiment("acopfbench", artifact_location=str(root / "artifacts"))
    parent = client.create_run(exp, tags={"acopfbench.kind": "sweep"}, run_name="sweep atlas")
    client.log_param(parent.info.run_id, "overrides", "experiment=atlas")
    job = client.create_run(exp, tags={"acopfbench.kind": "job", "mlflow.parentRunId": parent.info.run_id,
                                       "mlflow.source.git.commit": commit, "acopfbench.git_dirty": "false"})
    for k, v in {"case": "22", "method": "flat", "local_frac": 0.0, "seed": 0, "data.n_samples": 300}.items():
        client.log_param(job.info.run_id, k, v)
    for k, v in {"global_rate": 1.0, "cost_ratio_mean": 1.0, "convergence_rate": 1.0}.items():
        client.log_metric(job.info.run_id, k, v)
    client.set_terminated(job.info.run_id)
    client.set_terminated(parent.info.run_id)
    return uri


@pytest.mark.slow  # about 5 s: in make test-slow to keep make test under 3 min
def test_a_commit_tag_that_reads_as_an_option_never_reaches_git(tmp_path_factory, tmp_path, caplog):
    """A job whose ``mlflow.source.git.commit`` is ``--output=<file>``: git was handed it as an
    option and overwrote the file; now the tag is no commit id, reported as unknown with a warning,
    and the file is left as it was."""
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me\n")
    uri = _atlas_store(tmp_path_factory, tmp_path / "store", f"--output={victim}")
    out = tmp_path / "reports"
    out.mkdir()
    with caplog.at_level("WARNING", logger="acopfbench.reporting.atlas_inputs"):
        path = atlas.generate(parse_args([f"tracking.uri={uri}", f"report.out_dir={out}", "certify=false"]))
    assert victim.read_text() == "keep me\n"
    assert "which is not a commit id" in caplog.text and "--output=" in caplog.text
    row = pd.read_csv(out / "fig_atlas_networks.csv").set_index("network").loc["case22loop"]
    assert row.commit == "?"
    assert "| case22loop |" in path.read_text()


def test_a_commit_id_from_the_store_still_names_the_discovery_commit():
    """The checkout's own HEAD as a run's commit: git (with ``--end-of-options`` before it) names
    the last commit that changed discovery."""
    import subprocess
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10,
                              cwd=Path(__file__).resolve().parent).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        head = ""
    if not head:
        pytest.skip("not a git checkout")
    runs = pd.DataFrame([{"start_time": 0, "commit": head, "dirty": "false", "run_id": "r0"}])
    got = ar.discovery_version(runs)
    assert got.startswith(f"{head[:7]} (discovery ") and got.endswith(")")
    for bad in ("--output=x", "HEAD", "1234", "g" * 40, "0" * 41, "abc1234 --all"):
        runs.loc[0, "commit"] = bad
        assert ar.discovery_version(runs) == "?"
