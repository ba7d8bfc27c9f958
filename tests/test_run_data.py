"""Tests of acopfbench/bench/run_data.py's test loads of their own (``data.test_sampler``, out of
distribution): null keeps every dataset key, the config's digest, the MLflow params and the split
as they were; set, the method trains on the dataset's training split as before and is evaluated on
a second dataset drawn by the test sampler (its own key, the same build); a bad value exits 2 with
one line naming ``data.test_sampler.<key>`` before any network is solved."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf, open_dict

from acopfbench.app.schema import register
from acopfbench.app.settings import check_run_config
from acopfbench.bench.run_data import OOD_SEED_OFFSET, dataset_spec, ood_spec, run_network
from acopfbench.bench.tracked_job import _drop_null_unchanged, config_hash, ood_params
from acopfbench.core.errors import ConfigError
from acopfbench.tracking.tracker import flatten

from tests.conftest import shared_cache

REPO = Path(__file__).resolve().parents[1]
register()

pytestmark = pytest.mark.xdist_group("test_run_data")  # the two runs below, built once per worker

GLOCAL = "data.test_sampler={name: glocal, l: 0.8, u: 1.2, sigma: 0.15}"


def compose_cfg(*overrides):
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return compose("config", overrides=list(overrides))


@pytest.mark.parametrize("case, key", [("22", "04d2e243f52342d2"), ("39", "399f080dbd7aa0b3"),
                                       ("118", "a75e265723b7b6d1")])
def test_null_keeps_the_default_dataset_keys(case, key):
    cfg = compose_cfg(f"case={case}")
    assert cfg.data.test_sampler is None
    net = run_network(cfg)
    assert dataset_spec(cfg, net).key() == key and ood_spec(cfg, net) is None


def test_null_keeps_the_config_digest_and_the_params():
    """A null ``data.test_sampler`` is neither in the config's digest (``tracking.skip_finished``
    finds the runs made before the setting) nor in the MLflow params; a set one is in both."""
    cfg = compose_cfg()
    before = OmegaConf.create(OmegaConf.to_container(cfg))
    with open_dict(before):
        del before.data["test_sampler"]  # the config as composed before the setting existed
    assert config_hash(cfg) == config_hash(before) == "a4f4610bb0382c0bd30a"
    params = flatten(_drop_null_unchanged(OmegaConf.to_container(cfg, resolve=True)))
    assert not any(k.startswith("data.test_sampler") for k in params)
    ood = compose_cfg(GLOCAL)
    assert config_hash(ood) != config_hash(cfg)
    assert flatten(_drop_null_unchanged(OmegaConf.to_container(ood, resolve=True)))["data.test_sampler.u"] == 1.2


@pytest.mark.parametrize("overrides, want", [
    ((GLOCAL,), {"kind": "glocal", "l": 0.8, "u": 1.2, "sigma": 0.15, "noise": "lognormal"}),
    (("+data/sampler@data.test_sampler=glocal", "data.test_sampler.u=1.3"),
     {"kind": "glocal", "l": 0.8, "u": 1.3, "sigma": 0.15, "noise": "lognormal"}),
    (("data.test_sampler=per_load_uniform",), {"kind": "per_load_uniform", "l": 0.8, "u": 1.2, "q": "same"}),
    (("data.test_sampler={name: uniform_per_bus}",), {"kind": "uniform_per_bus", "variation": 0.01}),
])
def test_each_form_gives_the_test_dataset_its_own_spec(overrides, want):
    """The mapping, the group's file at the test sampler's place and a name alone; the test
    dataset's spec is the run's with the test sampler, the next seed, round(test_frac * n) loads,
    no Lagrangian variant (a null variation is the case's default: the same sampler, other draws)."""
    cfg = compose_cfg("case=22", "data.n_samples=300", *overrides)
    check_run_config(cfg)
    net = run_network(cfg)
    spec, test = dataset_spec(cfg, net), ood_spec(cfg, net)
    assert test.load_sampler.content(test.seed) == {**want, "seed": OOD_SEED_OFFSET}
    assert test.n_samples == 30 and test.lagrangian_variants == () and test.key() != spec.key()
    assert (test.certificate, test.discovery, test.shard_size) == (spec.certificate, spec.discovery, spec.shard_size)


@pytest.mark.parametrize("override, start", [
    ("data.test_sampler={name: glocal, l: 1.3, u: 1.2}", "data.test_sampler.l=1.3 is above data.test_sampler.u=1.2"),
    ("data.test_sampler={name: glocl}", "data.test_sampler.name='glocl': no such load sampler (did you mean glocal?)"),
    ("data.test_sampler={name: glocal, sigmaa: 0.1}",
     "data.test_sampler.sigmaa: not a parameter of the glocal sampler (did you mean sigma?)"),
    ("data.test_sampler={name: uniform_per_bus, variation: 1.5}",
     "data.test_sampler.variation=1.5: expected a number < 1"),
    ("data.test_sampler={name: profile, file: /nonexistent.csv}",
     "data.test_sampler.file='/nonexistent.csv': no such file"),
    ("data.test_sampler=3", "data.test_sampler=3: expected a sampler mapping"),
])
def test_bad_test_sampler_refused_naming_its_key(override, start):
    with pytest.raises(ConfigError) as ei:
        check_run_config(compose_cfg(override))
    assert str(ei.value).startswith(start) and "\n" not in str(ei.value), str(ei.value)


def test_cli_refuses_a_bad_test_sampler_before_any_work(tmp_path):
    """``case=118`` on an empty cache: exit 2, one line of stderr naming the key, no dataset folder."""
    cache = tmp_path / "cache"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HYDRA_FULL_ERROR": "0"}
    p = subprocess.run([sys.executable, "-m", "acopfbench", "method=flat", "case=118",
                        "data.test_sampler={name: glocal, l: 1.3, u: 1.2}", "tracking.enabled=false",
                        f"data.cache_dir={cache}", f"hydra.run.dir={tmp_path / 'run'}"],
                       capture_output=True, text=True, timeout=120, cwd=REPO, env=env)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "data.test_sampler.l=1.3 is above data.test_sampler.u=1.2" in lines[0], p.stderr
    assert not cache.exists() or not any(cache.iterdir())


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """The same small 22-bus run (20 loads, half of them the test split) in distribution and with
    glocal test loads, each run's training set and context kept."""
    from acopfbench.bench import experiment
    cache = shared_cache(tmp_path_factory)
    base = ["case=22", "method=flat", "data.n_samples=20", "data.test_frac=0.5", "data.certificate=false",
            "data.lagrangian_variants=[]", f"data.cache_dir={cache}", "tracking.enabled=false", "parallel.n_jobs=1",
            "solver.baselines=[]", "progress=false"]
    seen = []
    real = experiment.fit_predict

    def spy(method, name, ts, timeout_s=None):
        seen.append(ts)
        return real(method, name, ts, timeout_s)

    out = {}
    mp = pytest.MonkeyPatch()
    mp.setattr(experiment, "fit_predict", spy)
    try:
        for kind, extra in (("iid", []), ("ood", [GLOCAL])):
            run_dir = tmp_path_factory.mktemp(kind)
            cfg = compose_cfg(*base, *extra)
            outcome = experiment.run_job(cfg, run_dir, progress=False)
            out[kind] = {"cfg": cfg, "ts": seen[-1], "ctx": outcome.context, "metrics": outcome.metrics,
                         "instances": pd.read_parquet(run_dir / "instances.parquet")}
    finally:
        mp.undo()
    return out


@pytest.mark.slow  # two 22-bus runs, 20 + 10 loads labelled: about 30 s
def test_null_keeps_the_split(two_runs):
    """In distribution the test loads are the dataset's own split (:func:`draw_split` of its samples),
    and the context says so (``test_sampler`` None), with no out-of-distribution param."""
    from acopfbench.bench.run_data import get_dataset
    from acopfbench.data.trainset import draw_split
    iid = two_runs["iid"]
    assert iid["ctx"]["test_sampler"] is None and iid["ctx"]["test_dataset_key"] is None
    assert ood_params(iid["ctx"]) == {}
    _, ds = get_dataset(iid["cfg"], run_network(iid["cfg"]))  # read back from the cache
    test_ids, train_ids, _, _ = draw_split(ds.samples, 0, 0.5)
    assert list(iid["instances"]["sample"]) == list(test_ids) and list(iid["ts"].train["sample"]) == list(train_ids)


@pytest.mark.slow  # the same two runs
def test_glocal_test_loads_spread_while_training_stays_within_one_percent(two_runs):
    """With glocal test loads: the same dataset and training set as in distribution, training loads
    within +-1 % of the nominal total, test loads spread over the glocal range, each test load
    labelled (``n_optima``) and the test dataset named in the context and the params."""
    from acopfbench.grid.cases import load_case
    iid, ood = two_runs["iid"], two_runs["ood"]
    ctx, info = ood["ctx"], ood["ts"].info
    assert ctx["dataset_key"] == iid["ctx"]["dataset_key"]
    pd.testing.assert_frame_equal(ood["ts"].train, iid["ts"].train)
    nominal = float(np.sum(load_case("22").pd))
    train_factor = np.array([np.sum(p) for p in ood["ts"].train["pd"]]) / nominal
    assert train_factor.min() > 0.99 and train_factor.max() < 1.01
    f = ood["instances"]["load_factor"].to_numpy()
    assert f.max() - f.min() > 0.15 and (f < 0.95).any() and (f > 1.05).any()
    assert (ood["instances"]["n_optima"] >= 1).all() and not set(ood["instances"]["sample"]) - set(range(10))
    assert ctx["test_sampler"] == {"kind": "glocal", "l": 0.8, "u": 1.2, "sigma": 0.15, "noise": "lognormal",
                                   "seed": OOD_SEED_OFFSET}
    assert ctx["test_dataset_key"] not in (None, ctx["dataset_key"])
    assert info["test_dataset_samples"] == 10 == info["n_test"] + info["test_samples_without_global"]
    assert info["n_train"] == iid["ts"].info["n_train"] and info["n_test_in_distribution"] == 10
    assert ood["metrics"]["n_test"] == info["n_test"] == len(ood["instances"])
    params = ood_params(ctx)
    assert params["test_sampler"] == "glocal" and params["test_sampler.u"] == 1.2
    assert params["test_sampler.seed"] == OOD_SEED_OFFSET and params["test_dataset_key"] == ctx["test_dataset_key"]


@pytest.mark.slow  # the same two runs (their datasets read back from the cache)
def test_build_data_builds_the_test_dataset_too(two_runs, capsys):
    """``acopfbench-build-data`` with a test sampler pre-builds the test loads' dataset as well (the
    run's key), and prints nothing of it without one."""
    import json

    from acopfbench.app.build_data import _build
    for kind in ("iid", "ood"):
        cfg = two_runs[kind]["cfg"]
        assert _build(cfg, run_network(cfg)) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["key"] == two_runs[kind]["ctx"]["dataset_key"]
        assert (out.get("test_dataset") or {}).get("key") == two_runs[kind]["ctx"]["test_dataset_key"]
    assert out["test_dataset"]["n_samples"] == 10


def test_out_of_distribution_leaves_out_and_counts_the_unlabelled():
    """acopfbench/data/trainset.py's :func:`out_of_distribution` on a four-sample test dataset, one
    proved infeasible and one failed: the two labelled ones are the test split (in sample order,
    with their load, f_global and n_optima), the others counted and, with keep_infeasible, handed apart."""
    from acopfbench.data.dataset import LabelledDataset
    from acopfbench.data.trainset import TrainingSet, out_of_distribution
    pdv = [np.full(3, 1.0 + k / 10) for k in range(4)]
    samples = pd.DataFrame({"sample": range(4), "global_branch": [0, -1, 1, -1], "pd": pdv, "qd": pdv,
                            "f_global": [10.0, np.nan, 12.0, np.nan], "n_ok": [1, 0, 2, 0],
                            "status": ["ok", "infeasible", "ok", "failed"]})
    solutions = pd.DataFrame({"sample": [0, 2, 2], "branch": [0, 1, 0], "status": ["ok", "ok", "ok"],
                              "label": ["global", "global", "local"], "objective": [10.0, 12.0, 13.0]})
    test_ds = LabelledDataset(samples=samples, solutions=solutions, meta={})
    train = pd.DataFrame({"sample": [7, 8]})
    ts = TrainingSet(train=train, test=pd.DataFrame({"sample": [9]}), local_frac=0.0, n_local=0,
                     info={"n_train": 2, "n_test": 1})
    out = out_of_distribution(ts, test_ds, keep_infeasible=True)
    assert out.train is train and list(out.test["sample"]) == [0, 2]
    assert list(out.test["label_branch"]) == [0, 1] and list(out.test["n_optima"]) == [1, 2]
    assert list(out.test["f_global"]) == [10.0, 12.0] and np.array_equal(out.test["pd"][1], pdv[2])
    assert out.info == {"n_train": 2, "n_test": 2, "n_test_in_distribution": 1, "test_dataset_samples": 4,
                        "test_samples_without_global": 2, "n_unlabelled_test": 2}
    assert list(out.unlabelled_test["status"]) == ["infeasible", "failed"]
