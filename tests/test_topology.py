"""Topologies of a dataset (acopfbench.data.topology, ``data/topology=n-1``): every sample of an N-1 draw
has exactly one element out, an eligible one, drawn from (seed, k) alone; ``fixed`` keeps every key;
an N-1 dataset is labelled and certified on each sample's own network, with its statuses; a method
that does not take the topology is refused in one line before any network is read."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from acopfbench.bench.run_data import dataset_spec, run_network
from acopfbench.bench.settings import check_method_topology
from acopfbench.core.errors import ConfigError
from acopfbench.data.labelling import Branch, label_samples
from acopfbench.data.spec import DatasetSpec
from acopfbench.data.topology import TOPOLOGY_STREAM, make_topology
from acopfbench.grid.cases import load_case
from acopfbench.grid.outage import Outage, eligible_branches, islands, without
from acopfbench.opf.acopf import ACOPF, SolveResult
from tests.test_outage import TINY
from tests.test_schema import compose_cfg

REPO = Path(__file__).resolve().parents[1]
N1, N1_GEN = make_topology({"name": "n-1"}), make_topology({"name": "n-1-gen"})


@pytest.fixture(scope="module")
def net22():
    return load_case("22")


@pytest.fixture(scope="module")
def flat_branch(net22):
    """The 22-bus ring's global optimum at nominal load as the one nominal branch (from the flat
    start: no discovery, so the labelling tests stay fast)."""
    r = ACOPF(net22).solve()
    assert r.success
    return [Branch(index=0, objective=r.objective, found_by="flat", x=r.x, lam_x=r.lam_x, lam_g=r.lam_g)]


def test_every_n1_sample_has_one_eligible_branch_out_and_stays_connected():
    net = load_case("39")
    br, gen = N1.draw(net, range(200), seed=3)
    ok = set(eligible_branches(net).tolist())
    assert (gen == -1).all() and (br >= 0).all() and set(br.tolist()) <= ok
    assert len(set(br.tolist())) > len(ok) // 2  # drawn across the eligible set
    assert all(islands(net.n_bus, net.f_bus, net.t_bus, skip=int(b)) == 1 for b in set(br.tolist()))


def test_a_bridge_is_never_drawn(tmp_path):
    from acopfbench.grid.network import read_network
    p = tmp_path / "tiny4.m"
    p.write_text(TINY)
    br, _ = N1.draw(read_network(p), range(300), seed=0)
    assert set(br.tolist()) == {0, 1, 2, 3}  # never 4, the bridge to bus 4


def test_n1_gen_takes_one_eligible_generator_out(net22):
    br, gen = N1_GEN.draw(net22, range(100), seed=1)
    assert (br == -1).all() and (gen >= 1).all()  # never gen 0, the reference bus's only one
    assert N1_GEN.outages(net22, [5], 1) == [Outage(gen=int(gen[5]))]


@pytest.mark.parametrize("topology", [N1, N1_GEN])
def test_sample_k_depends_on_seed_and_k_alone(net22, topology):
    whole = np.stack(topology.draw(net22, range(60), seed=7))
    part = np.stack(topology.draw(net22, [59, 3, 17], seed=7))
    np.testing.assert_array_equal(whole[:, [59, 3, 17]], part)
    pool = topology.eligible(net22)
    k = 17
    want = pool[np.random.default_rng([7, k, TOPOLOGY_STREAM]).integers(len(pool))]
    assert whole[0 if topology.element == "branch" else 1, k] == want
    assert not np.array_equal(whole, np.stack(topology.draw(net22, range(60), seed=8)))


def test_fixed_keeps_every_key_and_the_others_have_their_own(net22):
    assert DatasetSpec(net22, topology=make_topology({"name": "fixed"})).key() == "04d2e243f52342d2"
    assert DatasetSpec(net22, topology=make_topology(None)).content() == DatasetSpec(net22).content()
    cfg = compose_cfg(["case=22", "data/topology=fixed"])
    assert dataset_spec(cfg, run_network(cfg)).key() == "04d2e243f52342d2"
    n1 = DatasetSpec(net22, topology=N1, lagrangian_variants=())
    gen = DatasetSpec(net22, topology=N1_GEN, lagrangian_variants=())
    assert len({n1.key(), gen.key(), DatasetSpec(net22, lagrangian_variants=()).key()}) == 3
    t = n1.content()["topology"]
    assert t["kind"] == "n-1" and t["element"] == "branch" and t["eligible"] == list(range(22)) and t["seed"] == 0
    assert DatasetSpec(net22, topology=N1, lagrangian_variants=(), seed=1).key() != n1.key()


def test_the_config_group_gives_the_spec_its_topology():
    cfg = compose_cfg(["case=22", "data/topology=n-1", "data.n_samples=40"])
    assert cfg.data.topology.name == "n-1"
    spec = dataset_spec(cfg, run_network(cfg))
    assert spec.sample_topology.name == "n-1" and spec.lagrangian_variants == () and spec.random_starts == 0
    assert compose_cfg(["data/topology=n-1-gen"]).data.topology.name == "n-1-gen"


@pytest.mark.parametrize("overrides, start", [
    (["data.topology.name=n-2"], "data.topology.name='n-2': no such topology (did you mean n-1?)"),
    (["+data.topology.k=2"], "data.topology.k: not a parameter of the fixed topology"),
])
def test_a_bad_topology_is_refused_naming_its_key(overrides, start):
    from acopfbench.app.settings import check_run_config
    with pytest.raises(ConfigError) as ei:
        check_run_config(compose_cfg(overrides))
    assert str(ei.value).startswith(start) and "\n" not in str(ei.value), str(ei.value)


def test_a_varying_topology_has_no_lagrangian_targets(net22):
    with pytest.raises(ConfigError, match=r"data\.lagrangian_variants=\['faithful'\]: the partial Lagrangian"):
        DatasetSpec(net22, topology=N1)


@pytest.mark.parametrize("topology", [N1, N1_GEN])
def test_an_n1_dataset_is_labelled_and_certified_on_each_samples_network(net22, flat_branch, topology):
    """Four samples of the ring, every start, SOC certificate: each row names its outage, has a
    status, is labelled with the optimum of the network without that element and certified by that
    network's relaxation (a bound of the intact network would sit below every N-1 optimum)."""
    spec = DatasetSpec(net22, n_samples=4, lagrangian_variants=(), topology=topology, random_starts=0)
    smp, sol = label_samples(spec, flat_branch, range(4))
    br, gen = spec.outages(range(4))
    assert smp.br_out.tolist() == br.tolist() and smp.gen_out.tolist() == gen.tolist()
    assert smp.status.tolist() == ["ok"] * 4 and smp.certified.all()
    assert (smp.lower_bound <= smp.f_global * (1 + 1e-12)).all()
    assert sol.groupby("sample").size().tolist() == [2] * 4  # the nominal branch's continuation, the flat start
    pd_, qd_ = spec.loads([2])
    o = Outage(branch=int(br[2]), gen=int(gen[2]))
    ref = ACOPF(without(net22, o)).solve(pd_[0], qd_[0])
    assert smp.f_global.iloc[2] == pytest.approx(ref.objective, rel=1e-7)
    intact = ACOPF(net22).solve(pd_[0], qd_[0]).objective
    assert smp.lower_bound.iloc[2] > intact  # proved on the modified network, above the intact optimum


def test_the_harness_solves_a_test_row_under_its_outage(net22):
    """A topology-agnostic method's final step (``Method.solve_instance``) solves the row's own network."""
    from types import SimpleNamespace

    from acopfbench.learning.methods.base import Context
    from acopfbench.learning.methods.baselines import FlatStart
    ctx = Context(net=net22, acopf=ACOPF(net22, outages=True), topology="n-1")
    m = FlatStart({}, ctx)
    row = SimpleNamespace(sample=0, pd=net22.pd, qd=net22.qd, br_out=4, gen_out=-1)
    rec = m.solve_instance(0, row, m.predict(pd.DataFrame({"sample": [0]})))
    assert isinstance(rec.result, SolveResult) and rec.result.success
    assert rec.result.objective == pytest.approx(ACOPF(without(net22, Outage(branch=4))).solve().objective, rel=1e-9)


def test_only_methods_that_take_the_topology_or_need_none_run_on_n1():
    from acopfbench.learning.methods.registry import topology_methods
    assert topology_methods() == ["default", "flat", "oracle", "oracle_label", "random"]
    for name in ("flat", "oracle_label"):
        check_method_topology(compose_cfg([f"method={name}", "data/topology=n-1"]))
    check_method_topology(compose_cfg(["method=regression"]))  # a fixed topology: every method
    with pytest.raises(ConfigError) as ei:
        check_method_topology(compose_cfg(["method=regression", "data/topology=n-1-gen"]))
    msg = str(ei.value)
    assert msg.startswith("method=regression does not take the topology") and "data.topology=n-1-gen" in msg
    assert "\n" not in msg and "flat" in msg


@pytest.mark.slow
def test_cli_refuses_a_topology_unaware_method_before_any_work(tmp_path):
    """``acopfbench method=lagrangian data/topology=n-1`` on an empty cache: exit 2, one line, no dataset."""
    cache = tmp_path / "cache"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HYDRA_FULL_ERROR": "0"}
    p = subprocess.run([sys.executable, "-m", "acopfbench", "method=lagrangian", "case=118", "data/topology=n-1",
                        "tracking.enabled=false", f"data.cache_dir={cache}", f"hydra.run.dir={tmp_path / 'run'}"],
                       capture_output=True, text=True, timeout=120, cwd=REPO, env=env)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "method=lagrangian does not take the topology" in lines[0], p.stderr
    assert not cache.exists()


@pytest.mark.slow
def test_a_tiny_n1_dataset_builds_with_its_topology_and_trains(tmp_path):
    """build_dataset (discovery, shards, meta) of 6 N-1 samples of the ring: the meta and the samples
    name the outage, and the training and test rows carry it."""
    from acopfbench.data.dataset import build_dataset
    from acopfbench.data.trainset import training_set
    net = load_case("22")
    spec = DatasetSpec(net, n_samples=12, lagrangian_variants=(), topology=N1, random_starts=0, shard_size=6)
    ds = build_dataset(spec, cache_dir=tmp_path, n_jobs=1, progress=False)
    assert ds.meta["content"]["topology"]["kind"] == "n-1" and (ds.samples.br_out >= 0).all()
    assert set(ds.samples.status) <= {"ok", "infeasible", "failed"}
    ts = training_set(ds, 0.0, seed=0, test_frac=0.25)
    assert {"br_out", "gen_out"} <= set(ts.train.columns) & set(ts.test.columns)
    s = ds.samples.set_index("sample")
    assert all(s.at[k, "br_out"] == b for k, b in zip(ts.test["sample"], ts.test["br_out"]))


def test_the_topology_is_in_the_params_and_the_digest_only_where_it_varies():
    from omegaconf import OmegaConf

    from acopfbench.bench.tracked_job import _drop_null_unchanged, config_hash, topology_params
    from acopfbench.tracking.tracker import flatten
    fixed, n1 = compose_cfg([]), compose_cfg(["data/topology=n-1"])
    assert config_hash(fixed) == "a4f4610bb0382c0bd30a" != config_hash(n1)  # the digest of every run before
    assert not any(k.startswith("data.topology") for k in flatten(_drop_null_unchanged(OmegaConf.to_container(fixed))))
    assert flatten(_drop_null_unchanged(OmegaConf.to_container(n1)))["data.topology.name"] == "n-1"
    assert topology_params({"topology": {"kind": "fixed"}}) == {"topology": "fixed"}
    assert topology_params({"topology": {"kind": "n-1", "element": "branch", "eligible": [0, 2, 5]}}) == {
        "topology": "n-1", "topology.element": "branch", "topology.n_eligible": 3}


@pytest.mark.slow
def test_a_flat_run_on_n1_solves_every_test_load_under_its_outage(tmp_path):
    """``method=flat data/topology=n-1`` on 20 samples of the ring: the context names the topology,
    and every test load's final solve reaches the label of its own network (the intact network's
    optimum is below every N-1 optimum of the ring)."""
    import json

    from acopfbench.bench.experiment import run_job
    cfg = compose_cfg(["method=flat", "case=22", "data/topology=n-1", "data.n_samples=20", "parallel.n_jobs=1",
                       "tracking.enabled=false", f"data.cache_dir={tmp_path / 'cache'}", "solver.baselines=[flat]"])
    out = run_job(cfg, tmp_path / "run", progress=False)
    assert out.context["topology"]["kind"] == "n-1" and out.metrics["convergence_rate"] == 1.0
    df = pd.read_parquet(tmp_path / "run" / "instances.parquet")
    np.testing.assert_allclose(df.objective, df.f_global, rtol=1e-7)
    assert json.loads((tmp_path / "run" / "context.json").read_text())["topology"]["element"] == "branch"


@pytest.mark.slow  # the exported folder of the fixture (about 12 s where no other test built it)
def test_a_topology_other_than_the_folders_is_refused_with_data_source(export22):
    from acopfbench.app.main import _adopt_source
    overrides = [f"data.source={export22.folder}", "data/topology=n-1", "method=flat"]
    with pytest.raises(ConfigError, match=r"^data\.topology=\{'name': 'n-1'\}: the exported folder .* was built with "
                                          r"data\.topology=\{'name': 'fixed'\}.*drop data\.topology="):
        _adopt_source(compose_cfg(overrides), overrides)
