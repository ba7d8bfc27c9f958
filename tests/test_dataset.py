"""Labelled datasets on the 22-bus ring: load sampling, both solution branches labelled against the
archived optima (4538.80 global, 5929.14 loop flow), the SOC certificate, the shard cache (reuse,
growth, resumption after an interrupted build), failed branches kept and counted, and the
training-set builder's exact share of local labels."""

from __future__ import annotations

import dataclasses
import fcntl
import hashlib
import json
import logging
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import acopfbench.data.dataset as dataset
import acopfbench.data.sharding as sharding
import acopfbench.data.spec as dataspec
import acopfbench.data.labelling as labelling
import acopfbench.certify.relaxation as relaxation
from acopfbench.opf.start import warm_start
from acopfbench.grid.cases import load_case
from acopfbench.data import (Branch, DatasetSpec, DatasetStore, LabelledDataset, build_dataset, check_split,
                             label_samples, lagrangian_targets, sample_loads, training_set)
from acopfbench.core.errors import CacheIntegrityError, ConfigError, DatasetError
from acopfbench.data.manifest import MANIFEST

CASE22_GLOBAL, CASE22_LOOPFLOW = 4538.80093, 5929.14142
N, SHARD = 20, 10

# one xdist worker for the whole file: its module fixtures are built once (tests/conftest.py)
pytestmark = pytest.mark.xdist_group("test_dataset")


@pytest.fixture(scope="module")
def net22():
    return load_case("22")


def _spec(net, **kw) -> DatasetSpec:
    base = dict(n_samples=N, shard_size=SHARD, certificate=True, lagrangian_variants=("faithful",))
    base.update(kw)
    return DatasetSpec(net, **base)


def _mtimes(root) -> dict:
    return {p.name: p.stat().st_mtime_ns for p in sorted(root.glob("shard-*.parquet"))}


@pytest.fixture(scope="module")
def built(net22, tmp_path_factory):
    """The small 22-bus dataset, built once (discovery + 20 labelled samples, ~5-10 s)."""
    cache = tmp_path_factory.mktemp("cache")
    spec = _spec(net22)
    ds = build_dataset(spec, cache_dir=cache, n_jobs=1, progress=False)
    root = cache / f"{net22.name}-{spec.key()}"
    return SimpleNamespace(spec=spec, cache=cache, root=root, ds=ds, mtimes=_mtimes(root))


@pytest.fixture
def cache_copy(built, tmp_path):
    """A private copy of the built cache (for tests that change it)."""
    dst = tmp_path / "cache"
    shutil.copytree(built.cache, dst)
    return dst, dst / built.root.name


@pytest.fixture
def shard_calls(monkeypatch):
    """Records which shards a build labels (n_jobs=1 runs them in this process)."""
    calls = []
    orig = sharding.process_shard

    def rec(spec, branches, shard, store_dir):
        calls.append(shard)
        return orig(spec, branches, shard, store_dir)

    monkeypatch.setattr(sharding, "process_shard", rec)
    return calls


def test_work_units_split_only_an_incomplete_last_round():
    class Store:  # shard 6's labels are written already
        def has_shard(self, k):
            return k == 6
    units = sharding.work_units
    assert units([0, 1, 2, 3], Store(), 2) == [(k, 0, 1) for k in (0, 1, 2, 3)]
    assert units([0, 1, 2], Store(), 2) == [(0, 0, 1), (1, 0, 1), (2, 0, 2), (2, 1, 2)]
    assert units([0, 1, 2, 3, 4], Store(), 3) == [(0, 0, 1), (1, 0, 1), (2, 0, 1)] + [
        (k, p, 3) for k in (3, 4) for p in range(3)]
    assert units([4, 5, 6], Store(), 2) == [(4, 0, 1), (5, 0, 1), (6, 0, 1)]  # labelled: only its targets
    assert units([3], Store(), 1) == [(3, 0, 1)]
    assert sharding.workers("dask", 8) == 1 and sharding.workers("loky", 2) == 2


def test_a_shard_labelled_in_parts_is_the_shard_labelled_whole(built, tmp_path):
    """The parts of a shard (labels and Lagrangian targets) concatenate to the rows of the shard
    labelled whole, value for value apart from the solver times."""
    spec, branches = built.spec, built.ds.branches
    (tmp_path / built.root.name).mkdir()
    store = DatasetStore(tmp_path / built.root.name)
    from acopfbench.data.sharding import label_part, write_parts
    write_parts(spec, store, 1, [label_part(spec, branches, 1, p, 2)[3] for p in range(2)])
    whole = DatasetStore(built.root)
    vkeys = {v: spec.variant_key(v) for v in spec.lagrangian_variants}
    for a, b in zip(store.read([1], vkeys), whole.read([1], vkeys)):
        assert list(a.columns) == list(b.columns) and list(a.dtypes) == list(b.dtypes) and len(a) == len(b) > 0
        for col in a.columns:
            if "time" in col:
                continue
            got = [np.asarray(v).tobytes() if isinstance(v, np.ndarray) else repr(v) for v in a[col]]
            want = [np.asarray(v).tobytes() if isinstance(v, np.ndarray) else repr(v) for v in b[col]]
            assert got == want, col


def _no_work(monkeypatch):
    """Make any discovery or labelling an error: what follows must come from the cache."""
    def boom(*a, **k):
        raise AssertionError("the cache should have been read, not rebuilt")
    monkeypatch.setattr(sharding, "process_shard", boom)
    monkeypatch.setattr(dataset, "nominal_branches", boom)
    monkeypatch.setattr(dataset, "discover", boom)


def _assert_same_content(a: LabelledDataset, b: LabelledDataset, rows=None):
    """Equal objectives, voltages, labels (IPOPT timings differ between builds)."""
    sa = a.solutions if rows is None else a.solutions[a.solutions["sample"] < rows]
    sb = b.solutions if rows is None else b.solutions[b.solutions["sample"] < rows]
    assert sa["sample"].tolist() == sb["sample"].tolist() and sa["branch"].tolist() == sb["branch"].tolist()
    assert sa["label"].tolist() == sb["label"].tolist() and sa["status"].tolist() == sb["status"].tolist()
    np.testing.assert_allclose(sa["objective"].to_numpy(), sb["objective"].to_numpy(), rtol=1e-10)
    for col in ("vm", "va", "lag_faithful_vm"):
        np.testing.assert_allclose(np.stack(sa[col]), np.stack(sb[col]), atol=1e-9)


# ------------------------------------------------------------------------------------------------
# sampling
# ------------------------------------------------------------------------------------------------

def test_sample_loads_reproducible_per_index(net22):
    pd_all, qd_all = sample_loads(net22, np.arange(10), 0.01, seed=3)
    pd_one, qd_one = sample_loads(net22, [7], 0.01, seed=3)
    pd_some, _ = sample_loads(net22, [9, 7, 2], 0.01, seed=3)
    np.testing.assert_array_equal(pd_one[0], pd_all[7])
    np.testing.assert_array_equal(qd_one[0], qd_all[7])
    np.testing.assert_array_equal(pd_some, pd_all[[9, 7, 2]])
    assert not np.array_equal(sample_loads(net22, [7], 0.01, seed=4)[0], pd_one)
    assert not np.array_equal(pd_all[0], pd_all[1])


def test_sample_loads_within_variation(net22):
    v = 0.05
    pds, qds = sample_loads(net22, np.arange(200), v, seed=0)
    on = net22.pd != 0
    f = pds[:, on] / net22.pd[on]
    assert np.all(f >= 1 - v) and np.all(f <= 1 + v)
    assert f.min() < 1 - 0.9 * v and f.max() > 1 + 0.9 * v  # the whole range is used
    np.testing.assert_array_equal(pds[:, ~on], 0.0)
    both = on & (net22.qd != 0)  # one factor per bus on Pd and Qd
    np.testing.assert_allclose(qds[:, both] / net22.qd[both], pds[:, both] / net22.pd[both], rtol=1e-12)
    for bad in (-0.1, 1.0):
        with pytest.raises(ValueError, match="load variation"):
            sample_loads(net22, [0], bad, seed=0)


# ------------------------------------------------------------------------------------------------
# labelling
# ------------------------------------------------------------------------------------------------

def test_branches_at_nominal_load(built):
    assert [b.objective for b in built.ds.branches] == pytest.approx([CASE22_GLOBAL, CASE22_LOOPFLOW], rel=1e-6)


def test_small_dataset_both_branches_labelled(built, net22):
    ds = built.ds
    assert len(ds.samples) == N and ds.samples["sample"].tolist() == list(range(N))
    sol = ds.solutions
    assert len(sol) == 2 * N  # one row per sample and branch
    assert (sol.status == "ok").all() and sol.success.all()
    assert sol["lag_faithful_success"].all()
    pds, qds = sample_loads(net22, np.arange(N), built.spec.variation, built.spec.seed)
    pd_, qd_ = ds.loads()
    np.testing.assert_array_equal(pd_, pds)
    np.testing.assert_array_equal(qd_, qds)
    for _, s in ds.samples.iterrows():
        rows = sol[sol["sample"] == s["sample"]].set_index("branch")
        assert s.global_branch == int(rows.objective.idxmin()) == 0  # global = the cheaper one
        assert rows.loc[0, "label"] == "global" and rows.loc[1, "label"] == "local"
        assert s.f_global == rows.loc[0, "objective"]
        assert rows.loc[0, "objective"] == pytest.approx(CASE22_GLOBAL, rel=0.01)
        assert rows.loc[1, "objective"] == pytest.approx(CASE22_LOOPFLOW, rel=0.01)
    s = ds.summary()
    assert s["branch0_ok"] == s["branch1_ok"] == N and s["samples_with_all_branches"] == N
    assert s["samples_without_global"] == 0 and s["lag_faithful_failed"] == 0


def test_certificate_on_22_ring(built):
    """The 22-bus ring's SOC relaxation is tight (Bukhsh et al. certify its global optimum; measured
    gap ~3.5e-8 at every sample), so every global label is certified; the bound never exceeds the
    global cost beyond IPOPT's tolerance."""
    s = built.ds.summary()
    assert s["certified"] == N and s["certified_share"] == 1.0 and s["soc_failed"] == 0
    assert s["gap_max"] < 1e-6
    smp = built.ds.samples
    assert (smp.lower_bound <= smp.f_global * (1 + 1e-7)).all()


def test_parquet_shards_carry_metadata(built):
    """Every shard file carries the dataset's content under b"acopfbench"; that content hashes to
    the key its directory is named after, so a shard alone says what it holds."""
    paths = sorted(built.root.glob("shard-*.parquet"))
    label_paths = [p for p in paths if ".lag-" not in p.name]
    variant_paths = [p for p in paths if ".lag-" in p.name]
    assert len(label_paths) == 2 * (N // SHARD) and len(variant_paths) == N // SHARD
    expected = json.loads(json.dumps(built.spec.content(), default=str))
    for p in paths:
        md = pq.read_schema(p).metadata
        assert b"acopfbench" in md
        meta = json.loads(md[b"acopfbench"])
        assert meta["content"] == expected
        key = hashlib.sha256(json.dumps(meta["content"], sort_keys=True, default=str).encode()).hexdigest()[:16]
        assert key == built.spec.key()
    for p in variant_paths:
        meta = json.loads(pq.read_schema(p).metadata[b"acopfbench"])
        vkey = hashlib.sha256(json.dumps(meta["variant"], sort_keys=True, default=str).encode()).hexdigest()[:12]
        assert vkey == built.spec.variant_key("faithful") and p.name.endswith(f"-{vkey}.parquet")


# ------------------------------------------------------------------------------------------------
# cache
# ------------------------------------------------------------------------------------------------

def test_second_build_reads_cache(built, monkeypatch):
    _no_work(monkeypatch)
    t0 = time.perf_counter()
    again = build_dataset(built.spec, cache_dir=built.cache, n_jobs=1, progress=False)
    assert time.perf_counter() - t0 < 2.0
    assert _mtimes(built.root) == built.mtimes
    _assert_same_content(again, built.ds)
    assert [b.objective for b in again.branches] == [b.objective for b in built.ds.branches]


def test_smaller_dataset_is_a_prefix_from_cache(built, monkeypatch):
    _no_work(monkeypatch)
    small = build_dataset(dataclasses.replace(built.spec, n_samples=7), cache_dir=built.cache, n_jobs=1,
                          progress=False)
    assert small.samples["sample"].tolist() == list(range(7)) and len(small.solutions) == 14
    _assert_same_content(small, built.ds, rows=7)


def test_larger_dataset_adds_only_new_shards(built, cache_copy, shard_calls, monkeypatch):
    cache, root = cache_copy
    monkeypatch.setattr(dataset, "nominal_branches", lambda *a, **k: pytest.fail("branches not reused"))
    before = _mtimes(root)
    big = build_dataset(dataclasses.replace(built.spec, n_samples=30), cache_dir=cache, n_jobs=1, progress=False)
    assert shard_calls == [2]
    after = _mtimes(root)
    assert {k: after[k] for k in before} == before
    vkey = built.spec.variant_key("faithful")
    assert set(after) - set(before) == {"shard-00002.samples.parquet", "shard-00002.solutions.parquet",
                                        f"shard-00002.lag-faithful-{vkey}.parquet"}
    assert big.samples["sample"].tolist() == list(range(30))
    _assert_same_content(big, built.ds, rows=N)
    assert (big.solutions.status == "ok").all()


def test_new_variant_adds_only_target_files(built, cache_copy, shard_calls, monkeypatch):
    """Asking for another Lagrangian variant computes only its target files: labels are reused."""
    cache, root = cache_copy
    monkeypatch.setattr(sharding, "label_samples", lambda *a, **k: pytest.fail("labels recomputed"))
    before = _mtimes(root)
    ds2 = build_dataset(dataclasses.replace(built.spec, lagrangian_variants=("faithful", "diffbound")),
                        cache_dir=cache, n_jobs=1, progress=False)
    after = _mtimes(root)
    assert {k: after[k] for k in before} == before
    vkey = built.spec.variant_key("diffbound")
    assert set(after) - set(before) == {f"shard-{k:05d}.lag-diffbound-{vkey}.parquet" for k in range(N // SHARD)}
    ok = ds2.solutions.status == "ok"
    assert ds2.solutions.loc[ok, "lag_diffbound_success"].all()
    assert "lag_diffbound_failed" in ds2.summary()


def test_interrupted_build_resumes(built, cache_copy, shard_calls):
    """A killed build leaves a missing shard file and a temporary file: the rerun labels only the
    missing shard, removes the temporary file without reading it, and gives the same dataset."""
    cache, root = cache_copy
    (root / "shard-00001.solutions.parquet").unlink()
    tmp = root / "shard-00001.solutions.tmp-123"
    tmp.write_bytes(b"half-written garbage, not parquet")
    stray = root / "shard-00000.samples.tmp-456"
    stray.write_bytes(b"garbage")
    kept = (root / "shard-00000.solutions.parquet").stat().st_mtime_ns
    ds = build_dataset(built.spec, cache_dir=cache, n_jobs=1, progress=False)
    assert shard_calls == [1]
    assert not tmp.exists() and not stray.exists()
    assert not list(root.glob("*.tmp-*"))
    assert (root / "shard-00000.solutions.parquet").stat().st_mtime_ns == kept
    _assert_same_content(ds, built.ds)


def test_cache_key(net22):
    spec = _spec(net22)
    key = spec.key()
    assert dataclasses.replace(spec, n_samples=4000).key() == key
    assert _spec(net22).key() == key  # a function of the content only
    for change in ({"variation": 0.02}, {"seed": 1}, {"certificate": False}):
        assert dataclasses.replace(spec, **change).key() != key, change
    # Lagrangian targets are cached per variant: the labels' key does not depend on which variants
    # are requested, each variant's key covers the labels' key and its own settings
    assert dataclasses.replace(spec, lagrangian_variants=("faithful", "box")).key() == key
    vk = {v: spec.variant_key(v) for v in ("faithful", "box", "diffbound", "adaptive")}
    assert len(set(vk.values())) == 4
    assert dataclasses.replace(spec, seed=1).variant_key("faithful") != vk["faithful"]
    with pytest.raises(ValueError, match="unknown Lagrangian variant"):
        spec.variant_key("nope")


def test_cache_key_changes_with_lagrangian_options(net22, monkeypatch):
    from acopfbench.opf import lagrangian
    spec = _spec(net22)
    key, vkey = spec.key(), spec.variant_key("faithful")
    monkeypatch.setitem(lagrangian.LAGRANGIAN_IPOPT_OPTIONS, "tol", 1e-4)
    assert spec.variant_key("faithful") != vkey and spec.key() == key


def test_cache_key_changes_with_relaxation(net22, monkeypatch):
    """A changed relaxation (its IPOPT settings or its version) must not serve stale certificates."""
    spec, plain = _spec(net22), _spec(net22, certificate=False)
    key, plain_key = spec.key(), plain.key()
    monkeypatch.setitem(relaxation.SOC_IPOPT_OPTIONS, "tol", 1e-4)
    assert spec.key() != key
    assert plain.key() == plain_key  # without a certificate the relaxation is not part of the content
    monkeypatch.undo()
    assert spec.key() == key
    monkeypatch.setattr(dataspec, "RELAXATION_VERSION", 999, raising=False)
    assert spec.key() != key


# ------------------------------------------------------------------------------------------------
# failed and vanished branches
# ------------------------------------------------------------------------------------------------

def _failing_track(monkeypatch, fail_branches):
    """Continuation of the given branches fails (IPOPT stopped after one iteration)."""
    orig = labelling._track

    def track(nlp, branch, pd_, qd_, spec, outage=None):
        if branch.index in fail_branches:
            return nlp.solve(pd_, qd_, start="flat", options={"max_iter": 1}, outage=outage), "warm"
        return orig(nlp, branch, pd_, qd_, spec, outage)

    monkeypatch.setattr(labelling, "_track", track)


def _labelled(built, samples, sols) -> LabelledDataset:
    meta = {"content": built.spec.content(),
            "variants": {v: built.spec.variant_content(v) for v in built.spec.lagrangian_variants}}
    return LabelledDataset(samples=samples, solutions=sols, meta=meta, branches=built.ds.branches)


def _with_targets(spec, branches, idx):
    """label_samples plus the faithful Lagrangian targets joined on (sample, branch)."""
    smp, sol = label_samples(spec, branches, idx)
    lag = lagrangian_targets(spec, sol, smp, "faithful")
    return smp, sol.merge(lag, on=["sample", "branch"], validate="one_to_one")


def test_failed_branch_kept_and_counted(built, monkeypatch):
    _failing_track(monkeypatch, {1})
    idx = [0, 1, 2]
    smp, sol = _with_targets(built.spec, built.ds.branches, idx)
    assert len(sol) == 2 * len(idx)
    bad = sol[sol.branch == 1]
    assert (bad.status == "failed").all() and (~bad.success).all()
    assert (bad.ipopt_status == "Maximum_Iterations_Exceeded").all()
    assert (bad.label == "none").all() and (bad.lag_faithful_status == "not_solved").all()
    assert np.isnan(np.stack(bad.lag_faithful_vm)).all()
    assert (sol[sol.branch == 0].label == "global").all()
    assert (smp.n_ok == 1).all() and (smp.global_branch == 0).all()
    s = _labelled(built, smp, sol).summary()
    assert s["branch1_failed"] == 3 and s["branch1_ok"] == 0 and s["branch0_ok"] == 3
    assert s["samples_with_all_branches"] == 0 and s["samples_without_global"] == 0
    assert s["lag_faithful_failed"] == 0  # failed branches are not Lagrangian failures


def test_global_branch_falls_back_to_flat_start(built, monkeypatch):
    _failing_track(monkeypatch, {0})
    smp, sol = label_samples(built.spec, built.ds.branches, [0])
    g = sol[sol.branch == 0].iloc[0]
    assert g.attempt == "flat" and g.status == "ok" and g.label == "global"
    assert g.objective == pytest.approx(built.ds.solutions.objective.iloc[0], rel=1e-8)


@pytest.fixture
def no_global(built, monkeypatch):
    """Samples 0-2 labelled with the nominal global branch lost (continuation and flat start fail)."""
    _failing_track(monkeypatch, {0})
    nlp = labelling._context(built.spec)["acopf"]
    orig = nlp.solve

    def solve(pd_=None, qd_=None, start="flat", options=None, seed=None, outage=None):
        if isinstance(start, str) and start == "flat":
            options = dict(options or {}, max_iter=1)
        return orig(pd_, qd_, start=start, options=options, seed=seed, outage=outage)

    monkeypatch.setattr(nlp, "solve", solve)
    return label_samples(built.spec, built.ds.branches, [0, 1, 2])


def test_no_global_when_global_branch_lost(built, no_global):
    """Without the nominal global branch no label is global: the local branch stays 'ok' but is
    labelled 'none', and the sample has no global cost or certificate."""
    smp, sol = no_global
    assert (smp.global_branch == -1).all() and smp.f_global.isna().all() and (~smp.certified).all()
    assert (sol[sol.branch == 0].status == "failed").all() and (sol[sol.branch == 0].attempt == "flat").all()
    assert (sol[sol.branch == 1].status == "ok").all()
    assert (sol.label == "none").all()
    s = _labelled(built, smp, sol).summary()
    assert s["samples_without_global"] == 3 and s["branch0_failed"] == 3 and s["samples_without_solution"] == 0


def test_summary_does_not_count_missing_global_as_other_branch(built, no_global):
    s = _labelled(built, *no_global).summary()
    assert s["global_not_branch0"] == 0


def test_training_set_skips_samples_without_global(built, no_global):
    smp, sol = no_global
    ds = built.ds
    mixed = LabelledDataset(samples=pd.concat([smp, ds.samples[ds.samples["sample"] >= 3]], ignore_index=True),
                            solutions=pd.concat([sol, ds.solutions[ds.solutions["sample"] >= 3]], ignore_index=True),
                            meta=ds.meta, branches=ds.branches)
    ts = training_set(mixed, 0.0)
    assert ts.info["samples_without_global"] == 3
    assert set(ts.train["sample"]) | set(ts.test["sample"]) == set(range(3, N))


def test_vanished_branch_is_merged(built):
    """A branch whose continuation lands on a cheaper branch's point is kept as merged_with_<j>."""
    b0 = built.ds.branches[0]
    twin = Branch(index=1, objective=b0.objective, found_by="copy", x=b0.x, lam_x=b0.lam_x, lam_g=b0.lam_g)
    smp, sol = _with_targets(built.spec, [b0, twin], [0, 1])
    t = sol[sol.branch == 1]
    assert (t.status == "merged_with_0").all() and (t.label == "none").all()
    assert (t.lag_faithful_status == "not_solved").all()
    assert (smp.n_ok == 1).all() and (smp.global_branch == 0).all()
    s = LabelledDataset(samples=smp, solutions=sol, meta={}, branches=[b0, twin]).summary()
    assert s["branch1_merged"] == 2 and s["branch1_ok"] == 0


def test_acopf_options_are_used(built):
    spec = dataclasses.replace(built.spec, acopf_options=dict(built.spec.acopf_options, max_iter=1),
                               certificate=False, lagrangian_variants=())
    _, sol = label_samples(spec, built.ds.branches, [0])
    assert (sol.iterations <= 1).all()


# ------------------------------------------------------------------------------------------------
# training sets
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("local_frac", [0.0, 0.25, 1.0])
def test_training_set_local_share(built, local_frac):
    ds = built.ds
    ts = training_set(ds, local_frac, seed=0)
    n_train, n_test = len(ts.train), len(ts.test)
    assert n_test == round(0.1 * N) and n_train == N - n_test
    assert ts.n_local == round(local_frac * n_train) == ts.info["n_local"]
    assert int((ts.train.label == "local").sum()) == ts.n_local
    assert set(ts.train["sample"]).isdisjoint(ts.test["sample"])
    assert set(ts.train["sample"]) | set(ts.test["sample"]) == set(range(N))
    gb = ds.samples.set_index("sample").global_branch
    loc = ts.train[ts.train.label == "local"]
    assert (loc.objective > loc.f_global).all() and (loc.label_branch != gb[loc["sample"]].to_numpy()).all()
    glo = ts.train[ts.train.label == "global"]
    np.testing.assert_array_equal(glo.objective.to_numpy(), glo.f_global.to_numpy())
    assert (ts.test.label == "global").all()
    assert (ts.test.label_branch.to_numpy() == gb[ts.test["sample"]].to_numpy()).all()
    np.testing.assert_array_equal(ts.test.objective.to_numpy(), ts.test.f_global.to_numpy())


def test_training_set_reproducible_with_seed(built):
    def picks(seed):
        ts = training_set(built.ds, 0.25, seed=seed)
        return ts.test["sample"].tolist(), ts.train["sample"].tolist(), ts.train["label"].tolist()

    assert picks(0) == picks(0)
    assert picks(0) != picks(1)


@pytest.mark.parametrize("bad", [-0.01, 1.01])
def test_training_set_local_frac_out_of_range(built, bad):
    with pytest.raises(ConfigError, match=rf"local_frac={bad}: expected a share in \[0, 1\]"):
        training_set(built.ds, bad)


def test_training_set_too_few_local_solutions_keeps_the_share_exact(built):
    """local_frac = 1 with a local optimum that vanished on some training loads (as on WB2): the
    training set keeps only loads that have one, so every training label is still strictly local;
    local_frac = 0.5 leaves out just enough loads without one; the test split is unchanged."""
    ds = built.ds
    full = training_set(ds, 1.0)
    sol = ds.solutions[~((ds.solutions.branch == 1) & (ds.solutions["sample"] < 5))].reset_index(drop=True)
    cut = LabelledDataset(samples=ds.samples, solutions=sol, meta=ds.meta, branches=ds.branches)
    no_local = set(full.train["sample"]) & set(range(5))
    assert no_local  # the dropped locals hit the training split
    ts = training_set(cut, 1.0)
    assert (ts.train.label == "local").all() and ts.n_local == len(ts.train)
    assert len(ts.train) == full.info["n_train"] - len(no_local)
    assert ts.info["train_left_out_without_local"] == len(no_local)
    assert not set(ts.train["sample"]) & no_local
    assert ts.test["sample"].tolist() == full.test["sample"].tolist()
    ts2 = training_set(cut, 0.5)
    assert ts2.n_local == round(0.5 * len(ts2.train)) == (ts2.train.label == "local").sum()


def test_training_set_local_shortfall_keep_warns_and_logs_the_share_achieved(built, caplog):
    """data.local_shortfall=keep: the training set keeps every sample, every one with a local
    solution is labelled local, the run warns and records the share it achieved; shrink (the
    default of training_set) records the exact share."""
    import logging
    ds = built.ds
    full = training_set(ds, 1.0)
    sol = ds.solutions[~((ds.solutions.branch == 1) & (ds.solutions["sample"] < 5))].reset_index(drop=True)
    cut = LabelledDataset(samples=ds.samples, solutions=sol, meta=ds.meta, branches=ds.branches)
    no_local = set(full.train["sample"]) & set(range(5))
    with caplog.at_level(logging.WARNING):
        ts = training_set(cut, 1.0, local_shortfall="keep")
    assert len(ts.train) == full.info["n_train"] and ts.n_local == full.info["n_train"] - len(no_local)
    assert set(ts.train[ts.train.label == "global"]["sample"]) == no_local
    assert ts.info["local_frac_achieved"] == pytest.approx(ts.n_local / len(ts.train)) and ts.info["local_frac_achieved"] < 1
    assert "local_frac achieved" in caplog.text
    assert training_set(cut, 1.0).info["local_frac_achieved"] == 1.0  # shrink: exact on fewer samples
    half = training_set(cut, 0.5, local_shortfall="keep")  # enough local solutions: the share asked, no shortfall
    assert half.n_local == round(0.5 * len(half.train)) and len(half.train) == full.info["n_train"]
    with pytest.raises(ConfigError, match="data.local_shortfall='grow'"):
        training_set(ds, 0.5, local_shortfall="grow")


def test_training_set_keep_infeasible_hands_the_unlabelled_samples_apart(built):
    """data.keep_infeasible: the infeasible and failed samples reach the method in their own split
    (its own seed stream), the labelled split unchanged; off (the default), none."""
    ds = built.ds
    smp = ds.samples.copy()
    smp["status"] = "ok"
    smp.loc[smp["sample"].isin([3, 7, 11]), "status"] = "infeasible"
    smp.loc[smp["sample"] == 13, "status"] = "failed"
    smp.loc[smp.status != "ok", "global_branch"] = -1
    cut = LabelledDataset(samples=smp, solutions=ds.solutions, meta=ds.meta, branches=ds.branches)
    plain = training_set(cut, 0.5)
    assert plain.unlabelled_train is None and plain.unlabelled_test is None
    ts = training_set(cut, 0.5, keep_infeasible=True)
    un = pd.concat([ts.unlabelled_train, ts.unlabelled_test])
    assert sorted(un["sample"]) == [3, 7, 11, 13] and set(un.status) == {"infeasible", "failed"}
    assert ts.info["n_unlabelled_train"] + ts.info["n_unlabelled_test"] == 4
    assert ts.train["sample"].tolist() == plain.train["sample"].tolist()
    assert not set(un["sample"]) & (set(ts.train["sample"]) | set(ts.test["sample"]))


def test_training_set_without_any_local_solution(built):
    ds = built.ds
    sol = ds.solutions[ds.solutions.branch == 0].reset_index(drop=True)
    cut = LabelledDataset(samples=ds.samples, solutions=sol, meta=ds.meta, branches=ds.branches)
    with pytest.raises(DatasetError, match="none of the .* training samples has one"):
        training_set(cut, 0.25)
    assert training_set(cut, 0.0).n_local == 0


# ------------------------------------------------------------------------------------------------
# cache integrity: manifest SHA-256 and Parquet page checksums, verified before any use
# ------------------------------------------------------------------------------------------------

def _flip(path):
    """Flip bytes spread over the middle half of the file (data pages, not only the footer)."""
    b = bytearray(path.read_bytes())
    for pos in range(len(b) // 4, 3 * len(b) // 4, max(1, len(b) // 7)):
        b[pos] ^= 0x5A
    path.write_bytes(bytes(b))


def _rewrite_scaled(path, column="f_global", factor=0.97):
    """Rewrite as *valid* Parquet with one column scaled, the schema metadata kept."""
    t = pq.read_table(path)
    df = t.to_pandas()
    df[column] = df[column] * factor
    pq.write_table(pa.Table.from_pandas(df, preserve_index=False).replace_schema_metadata(t.schema.metadata), path)
    assert pq.read_schema(path).metadata[b"acopfbench"] == t.schema.metadata[b"acopfbench"]


def _truncate(path):
    b = path.read_bytes()
    path.write_bytes(b[: len(b) // 2])


CORRUPTIONS = {"flipped": _flip, "rewritten": _rewrite_scaled, "truncated": _truncate}


def _drop_from_manifest(root, name):
    """Remove one file's entry from manifest.json, keeping the manifest itself consistent."""
    doc = json.loads((root / MANIFEST).read_text())
    del doc["files"][name]
    doc["digest"] = hashlib.sha256(json.dumps(doc["files"], sort_keys=True).encode()).hexdigest()
    (root / MANIFEST).write_text(json.dumps(doc))


def _warned(caplog, path) -> bool:
    return any(r.levelno == logging.WARNING and str(path) in r.getMessage() for r in caplog.records)


def test_manifest_holds_every_file(built):
    """Every file of the dataset folder is listed with its size and SHA-256; the Parquet files
    carry page checksums (a flipped byte inside a data page fails pyarrow's CRC check)."""
    doc = json.loads((built.root / MANIFEST).read_text())
    names = {p.name for p in built.root.iterdir() if not p.name.startswith(".") and p.name != MANIFEST}
    assert names == set(doc["files"])
    assert {"meta.json", "branches.npz", "branches.json"} <= names
    for name, entry in doc["files"].items():
        data = (built.root / name).read_bytes()
        assert entry == {"sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}, name
    data = (built.root / "shard-00000.solutions.parquet").read_bytes()
    crc_errors = 0
    for pos in range(len(data) // 4, 3 * len(data) // 4, len(data) // 20):
        bad = bytearray(data)
        bad[pos] ^= 0x5A
        try:
            pq.read_table(pa.BufferReader(bytes(bad)), page_checksum_verification=True)
        except OSError as exc:
            crc_errors += "CRC checksum verification failed" in str(exc)
    assert crc_errors >= 5


@pytest.mark.parametrize("corruption", sorted(CORRUPTIONS))
@pytest.mark.parametrize("kind", ["samples", "solutions"])
def test_corrupted_shard_is_reported_and_rebuilt(built, cache_copy, shard_calls, caplog, corruption, kind):
    """Flipped bytes, a valid Parquet rewrite with f_global * 0.97 (metadata kept) and a truncated
    file are all detected: the build warns naming the file, relabels that shard only, and the
    dataset equals the clean one (labelling is deterministic)."""
    cache, root = cache_copy
    path = root / f"shard-00001.{kind}.parquet"
    if corruption == "rewritten":
        _rewrite_scaled(path, column="f_global" if kind == "samples" else "objective")
    else:
        CORRUPTIONS[corruption](path)
    with caplog.at_level(logging.WARNING):
        ds = build_dataset(built.spec, cache_dir=cache, n_jobs=1, progress=False)
    assert _warned(caplog, path)
    assert shard_calls == [1]
    _assert_same_content(ds, built.ds)
    np.testing.assert_array_equal(ds.samples.f_global.to_numpy(), built.ds.samples.f_global.to_numpy())
    assert DatasetStore(root).problem(path) is None  # the rebuilt file verifies


def test_corrupted_target_file_recomputes_only_targets(built, cache_copy, caplog, monkeypatch):
    cache, root = cache_copy
    monkeypatch.setattr(sharding, "label_samples", lambda *a, **k: pytest.fail("labels recomputed"))
    path = root / f"shard-00000.lag-faithful-{built.spec.variant_key('faithful')}.parquet"
    _rewrite_scaled(path, column="lag_faithful_iterations", factor=2)
    with caplog.at_level(logging.WARNING):
        ds = build_dataset(built.spec, cache_dir=cache, n_jobs=1, progress=False)
    assert _warned(caplog, path)
    _assert_same_content(ds, built.ds)
    assert ds.solutions.lag_faithful_iterations.tolist() == built.ds.solutions.lag_faithful_iterations.tolist()


@pytest.mark.parametrize("name", ["branches.npz", "branches.json", "meta.json"])
def test_corrupted_branches_or_meta_rebuilt(built, cache_copy, caplog, name):
    cache, root = cache_copy
    _flip(root / name)
    with caplog.at_level(logging.WARNING):
        ds = build_dataset(built.spec, cache_dir=cache, n_jobs=1, progress=False)
    assert _warned(caplog, root / name)
    assert [b.objective for b in ds.branches] == [b.objective for b in built.ds.branches]
    for a, b in zip(ds.branches, built.ds.branches):
        np.testing.assert_array_equal(a.x, b.x)
    _assert_same_content(ds, built.ds)
    assert ds.meta["content"] == json.loads(json.dumps(built.spec.content(), default=str))


def test_file_missing_from_manifest_is_not_used(built, cache_copy, shard_calls, caplog):
    cache, root = cache_copy
    _drop_from_manifest(root, "shard-00000.solutions.parquet")
    with caplog.at_level(logging.WARNING):
        ds = build_dataset(built.spec, cache_dir=cache, n_jobs=1, progress=False)
    assert _warned(caplog, root / "shard-00000.solutions.parquet")
    assert "not listed in manifest.json" in caplog.text
    assert shard_calls == [0]
    _assert_same_content(ds, built.ds)


def test_damaged_manifest_rebuilds_everything(built, cache_copy, shard_calls, caplog):
    cache, root = cache_copy
    doc = json.loads((root / MANIFEST).read_text())
    doc["files"]["shard-00000.samples.parquet"]["sha256"] = "0" * 64  # entries no longer match the digest
    (root / MANIFEST).write_text(json.dumps(doc))
    with caplog.at_level(logging.WARNING):
        ds = build_dataset(built.spec, cache_dir=cache, n_jobs=1, progress=False)
    assert _warned(caplog, root / MANIFEST)
    assert sorted(shard_calls) == [0, 1]
    _assert_same_content(ds, built.ds)


@pytest.fixture
def read_only(monkeypatch):
    """The dataset folder reads as not writable (the tests run as root, for whom permissions do not
    bind; the probe is what build_dataset asks)."""
    monkeypatch.setattr(DatasetStore, "writable", lambda self: False)


@pytest.mark.parametrize("corruption", sorted(CORRUPTIONS))
def test_read_only_cache_refuses_corrupted_file(built, cache_copy, read_only, monkeypatch, corruption):
    cache, root = cache_copy
    _no_work(monkeypatch)
    path = root / "shard-00000.samples.parquet"
    CORRUPTIONS[corruption](path)
    before = {p.name: p.stat().st_mtime_ns for p in root.iterdir()}
    with pytest.raises(CacheIntegrityError) as exc:
        build_dataset(built.spec, cache_dir=cache, n_jobs=1, progress=False)
    msg = str(exc.value)
    assert str(path) in msg and "not writable" in msg
    assert f"python -m acopfbench.build_data case=case22loop data.n_samples={N}" in msg
    assert f"data.shard_size={SHARD}" in msg and f"data.cache_dir={cache}" in msg
    assert {p.name: p.stat().st_mtime_ns for p in root.iterdir()} == before  # nothing written


def test_read_only_cache_missing_shard(built, cache_copy, read_only, monkeypatch):
    cache, root = cache_copy
    _no_work(monkeypatch)
    with pytest.raises(CacheIntegrityError, match="shard-00002.samples.parquet: missing"):
        build_dataset(dataclasses.replace(built.spec, n_samples=30), cache_dir=cache, n_jobs=1, progress=False)


def test_read_only_clean_cache_is_read(built, cache_copy, read_only, monkeypatch):
    cache, root = cache_copy
    _no_work(monkeypatch)
    ds = build_dataset(built.spec, cache_dir=cache, n_jobs=1, progress=False)
    _assert_same_content(ds, built.ds)


def test_read_only_cache_with_damaged_manifest(built, cache_copy, read_only, monkeypatch):
    cache, root = cache_copy
    _no_work(monkeypatch)
    (root / MANIFEST).write_text("{ not json")
    with pytest.raises(CacheIntegrityError, match=r"manifest\.json: not a valid manifest.*not writable"):
        build_dataset(built.spec, cache_dir=cache, n_jobs=1, progress=False)


def test_verified_read_refuses_altered_bytes(built, cache_copy):
    """The store never parses bytes it has not verified."""
    _, root = cache_copy
    store = DatasetStore(root)
    path = root / "shard-00000.samples.parquet"
    assert store.read_frame(path).f_global.tolist() == built.ds.samples.f_global.iloc[:SHARD].tolist()
    _rewrite_scaled(path)
    with pytest.raises(CacheIntegrityError, match="shard-00000.samples.parquet"):
        store.read_frame(path)
    with pytest.raises(CacheIntegrityError, match="missing"):
        store.read_frame(root / "shard-00099.samples.parquet")


def _compose(tmp, *overrides):
    from hydra import compose, initialize_config_dir

    from acopfbench.app.schema import register
    register()
    conf = Path(__file__).resolve().parent.parent / "conf"
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        return compose("config", overrides=["tracking.enabled=false", f"data.cache_dir={tmp / 'datasets'}",
                                             "parallel.n_jobs=1", "progress=false", *overrides])


@pytest.mark.slow  # an end-to-end run of 6-17 s: in make test-slow, so that make test stays under 3 min
def test_run_metrics_unchanged_by_corrupted_cache(tmp_path, caplog):
    """End to end (experiment.run, method=flat, 22-bus, 40 samples): a cache whose samples shards
    were rewritten with f_global * 0.97 is rebuilt and the run's metrics equal the clean run's; a
    read-only copy of the corrupted cache stops the run naming the file."""
    from acopfbench.bench.experiment import run
    cfg = _compose(tmp_path, "method=flat", "case=22", "data.n_samples=40", "data.shard_size=20")
    clean = run(cfg, tmp_path / "clean", progress=False)
    assert clean["cost_ratio_mean"] == pytest.approx(1.0, abs=1e-6) and clean["global_rate"] == 1.0
    (root,) = [p for p in (tmp_path / "datasets").iterdir() if p.name != dataset.DISCOVERY_CACHE]
    pristine = tmp_path / "pristine"
    shutil.copytree(root, pristine)
    for k in (0, 1):
        _rewrite_scaled(root / f"shard-{k:05d}.samples.parquet")
    with caplog.at_level(logging.WARNING):
        again = run(cfg, tmp_path / "corrupted", progress=False)
    assert _warned(caplog, root / "shard-00000.samples.parquet")
    timing = ("time", "speedup", "saving")
    same = {k: v for k, v in clean.items() if not any(t in k for t in timing)}
    assert {k: again[k] for k in same} == same
    shutil.rmtree(root)
    shutil.copytree(pristine, root)
    _rewrite_scaled(root / "shard-00001.samples.parquet")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(DatasetStore, "writable", lambda self: False)
        with pytest.raises(CacheIntegrityError, match="shard-00001.samples.parquet"):
            run(cfg, tmp_path / "read-only", progress=False)


# ------------------------------------------------------------------------------------------------
# concurrent builds of one dataset
# ------------------------------------------------------------------------------------------------

def test_build_waits_for_lock_and_keeps_others_tmp_files(built, cache_copy):
    """While another process holds the folder's lock, a build waits and leaves that process's
    temporary file alone; once the lock is free the stale file is removed and the dataset read."""
    cache, root = cache_copy
    theirs = root / "shard-00000.samples.parquet.tmp-999999-abcd"
    theirs.write_bytes(b"being written by the lock holder")
    fd = os.open(root / ".lock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    out = {}
    th = threading.Thread(target=lambda: out.update(ds=build_dataset(built.spec, cache_dir=cache, n_jobs=1,
                                                                     progress=False)))
    th.start()
    try:
        th.join(1.5)
        assert th.is_alive() and theirs.exists()
    finally:
        os.close(fd)
    th.join(60)
    assert not th.is_alive() and not theirs.exists()
    _assert_same_content(out["ds"], built.ds)


def _frames_without_timings(root):
    out = {}
    for p in sorted(root.glob("shard-*.parquet")):
        df = pq.read_table(p).to_pandas()
        df = df[[c for c in df.columns if not c.endswith("time_s")]]
        out[p.name] = df.map(lambda v: tuple(np.asarray(v).tolist()) if isinstance(v, np.ndarray) else v)
    return out


def _build_cli(cache, n, log, *extra):
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parent.parent), OMP_NUM_THREADS="1")
    return subprocess.Popen([sys.executable, "-m", "acopfbench.build_data", "case=22", f"data.n_samples={n}",
                             f"data.cache_dir={cache}", *extra], env=env, stdout=log, stderr=subprocess.STDOUT)


@pytest.mark.slow  # two build_data processes and a third build (the 400-sample one was slow before)
@pytest.mark.parametrize("n,extra,hold", [
    (20, ("data.shard_size=10", "parallel.n_jobs=1"), True),
    (400, (), False),
])
def test_two_concurrent_build_processes(tmp_path, n, extra, hold):
    """Two build_data processes started together on one empty cache both exit 0, and the files
    equal a single build's (timing columns aside).  With ``hold`` the test holds the dataset
    folder's lock until both processes wait for it, so that they surely contend."""
    from acopfbench.bench.run_data import dataset_spec, get_dataset
    cfg = _compose(tmp_path / "single", "case=22", f"data.n_samples={n}", *extra)
    spec = dataset_spec(cfg, load_case("22"))
    shared = tmp_path / "shared" / f"{spec.net.name}-{spec.key()}"
    fd = None
    if hold:
        shared.mkdir(parents=True)
        fd = os.open(shared / ".lock", os.O_RDWR | os.O_CREAT)
        fcntl.flock(fd, fcntl.LOCK_EX)
    logs = [tmp_path / f"build{i}.log" for i in range(2)]
    try:
        procs = [_build_cli(tmp_path / "shared", n, open(log, "w"), *extra) for log in logs]
        if hold:
            t_end = time.monotonic() + 300
            while sum("waiting for its lock" in log.read_text() for log in logs) < 2:
                assert time.monotonic() < t_end and all(p.poll() is None for p in procs), \
                    [log.read_text() for log in logs]
                time.sleep(0.2)
    finally:
        if fd is not None:
            os.close(fd)
    rcs = [p.wait(timeout=600) for p in procs]
    assert rcs == [0, 0], [log.read_text() for log in logs]
    get_dataset(cfg, load_case("22"), progress=False)  # the same dataset built alone
    alone = tmp_path / "single" / "datasets" / shared.name
    a, b = _frames_without_timings(shared), _frames_without_timings(alone)
    assert list(a) == list(b) and len(a) == 3 * -(-n // spec.shard_size)
    for name in a:
        pd.testing.assert_frame_equal(a[name], b[name], check_exact=True, obj=name)
    assert not list(shared.glob("*.tmp-*"))
    assert DatasetStore(shared).manifest_problem() is None
    assert all(DatasetStore(shared).problem(p) is None for p in shared.iterdir()
               if not p.name.startswith(".") and p.name != MANIFEST)


# ------------------------------------------------------------------------------------------------
# the label guard: a retry must reach its own branch's KKT point
# ------------------------------------------------------------------------------------------------

def _retry_from(monkeypatch, spec, branch: Branch):
    """The flat-start retry of the nominal global branch lands where a warm start from ``branch``
    leads (the 22-bus loop-flow point for branch 1)."""
    nlp = labelling._context(spec)["acopf"]
    orig = nlp.solve

    def solve(pd_=None, qd_=None, start="flat", options=None, seed=None, outage=None):
        if isinstance(start, str) and start == "flat":
            start = warm_start(None, spec.warm_options, kind="continuation", x=branch.x, lam_x=branch.lam_x,
                               lam_g=branch.lam_g)
        return orig(pd_, qd_, start=start, options=options, seed=seed, outage=outage)

    monkeypatch.setattr(nlp, "solve", solve)


@pytest.mark.parametrize("branch1_fails", [False, True])
def test_retry_landing_on_local_point_is_not_labelled_global(built, monkeypatch, branch1_fails):
    """Branch 0's continuation fails and its flat-start retry lands on the loop-flow (local) point:
    branch 0 is recorded as landed_on_branch_1, nothing of the sample is labelled global (so no
    local cost is ever called global), and the summary counts it.  With branch 1 lost as well only
    the nominal objectives can tell, and they do."""
    _failing_track(monkeypatch, {0, 1} if branch1_fails else {0})
    _retry_from(monkeypatch, built.spec, built.ds.branches[1])
    idx = [0, 1, 2]
    smp, sol = _with_targets(built.spec, built.ds.branches, idx)
    b0 = sol[sol.branch == 0]
    assert (b0.status == "landed_on_branch_1").all() and b0.success.all() and (b0.attempt == "flat").all()
    np.testing.assert_allclose(b0.objective.to_numpy(), CASE22_LOOPFLOW, rtol=0.01)  # it did land there
    assert (sol.label != "global").all() and (smp.global_branch == -1).all() and smp.f_global.isna().all()
    assert (b0.lag_faithful_status == "not_solved").all()
    s = _labelled(built, smp, sol).summary()
    assert s["branch0_landed"] == 3 and s["branch0_ok"] == 0 and s["branch0_failed"] == 0
    assert s["samples_without_global"] == 3
    assert s["branch1_failed"] == (3 if branch1_fails else 0)


@pytest.mark.slow  # a test of about 5 s: in make test-slow, so that make test stays under 3 min
def test_retry_on_a_twin_point_is_judged_by_voltages(built, monkeypatch):
    """Two branches of equal nominal cost (the ring's loop flow circulating either way, the
    discovery's variant): a fallback of one that reaches the other's point has the right objective,
    so the voltages decide (the same point as the other branch's own continuation)."""
    res = dataset.discover(built.spec.net)
    a, twin = res.optima[1].result, res.optima[1].variants[0]
    assert np.max(np.abs(np.angle(np.exp(1j * (a.va - twin.va))))) > 1.0  # a different point
    b0, b1 = built.ds.branches
    b2 = Branch(index=2, objective=b1.objective, found_by="variant", x=twin.x, lam_x=twin.lam_x, lam_g=twin.lam_g)
    orig = labelling._track

    def track(nlp, branch, pd_, qd_, spec, outage=None):
        if branch.index == 1:  # its continuation "fails over" to the twin's point
            return orig(nlp, b2, pd_, qd_, spec, outage)[0], "primal"
        return orig(nlp, branch, pd_, qd_, spec, outage)

    monkeypatch.setattr(labelling, "_track", track)
    smp, sol = label_samples(built.spec, [b0, b1, b2], [0, 1])
    st = sol.pivot(index="sample", columns="branch", values="status")
    assert (st[0] == "ok").all() and (st[1] == "landed_on_branch_2").all() and (st[2] == "ok").all()
    assert (smp.global_branch == 0).all()
    lab = sol.pivot(index="sample", columns="branch", values="label")
    assert (lab[0] == "global").all() and (lab[1] == "none").all() and (lab[2] == "local").all()


def test_retry_reaching_its_own_point_is_accepted(built, monkeypatch):
    """The guard accepts a retry that reaches its own branch (the flat start finds the global)."""
    _failing_track(monkeypatch, {0})
    smp, sol = label_samples(built.spec, built.ds.branches, [0, 1])
    assert (sol[sol.branch == 0].status == "ok").all() and (smp.global_branch == 0).all()


# ------------------------------------------------------------------------------------------------
# degenerate sizes, every sample infeasible, a single optimum
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("key,value", [("n_samples", 0), ("n_samples", -3), ("n_samples", 2.5),
                                       ("shard_size", 0), ("shard_size", -1)])
def test_spec_rejects_degenerate_sizes(net22, monkeypatch, key, value):
    _no_work(monkeypatch)
    with pytest.raises(ConfigError, match=rf"data\.{key}={value}: must be an integer >= 1"):
        _spec(net22, **{key: value})


@pytest.mark.parametrize("override,key", [("data.n_samples=0", "data.n_samples"),
                                          ("data.shard_size=0", "data.shard_size")])
def test_run_config_with_degenerate_size_fails_before_any_solve(tmp_path, monkeypatch, override, key):
    from acopfbench.bench.run_data import dataset_spec
    _no_work(monkeypatch)
    cfg = _compose(tmp_path, "case=22", override)
    with pytest.raises(ConfigError, match=key):
        dataset_spec(cfg, load_case("22"))


def test_spec_rejects_variation_out_of_range(net22):
    with pytest.raises(ConfigError, match=r"data\.variation=1\.0"):
        _spec(net22, variation=1.0)


def test_training_set_refuses_empty_test_split(built, monkeypatch):
    """5 samples at test_frac 0.1: round(0.5) = 0 test samples; the error names the sizes and the
    smallest n_samples that works (6)."""
    _no_work(monkeypatch)
    small = build_dataset(dataclasses.replace(built.spec, n_samples=5), cache_dir=built.cache, n_jobs=1,
                          progress=False)
    with pytest.raises(DatasetError) as exc:
        training_set(small, 0.0)
    msg = str(exc.value)
    assert "5 samples" in msg and "data.test_frac=0.1" in msg and "0 test" in msg
    assert "data.n_samples >= 6" in msg
    ts = training_set(build_dataset(dataclasses.replace(built.spec, n_samples=6), cache_dir=built.cache,
                                    n_jobs=1, progress=False), 0.0)
    assert (len(ts.train), len(ts.test)) == (5, 1)


def test_training_set_refuses_empty_training_split(built):
    with pytest.raises(DatasetError, match="0 training"):
        training_set(built.ds, 0.0, test_frac=0.99)
    for bad in (0.0, 1.0):
        with pytest.raises(ConfigError, match=r"data\.test_frac"):
            training_set(built.ds, 0.0, test_frac=bad)


def test_min_samples():
    from acopfbench.data.checks import min_samples
    assert min_samples(0.1) == 6  # round(0.5) = 0 test samples at n = 5
    for tf in (0.001, 0.01, 0.05, 0.1, 0.15, 0.2, 1 / 3, 0.5, 0.7, 0.9, 0.95):
        brute = next(n for n in range(1, 10_000) if 1 <= round(tf * n) <= n - 1)
        assert min_samples(tf) == brute, tf


def test_check_split_counts_dropped_samples():
    with pytest.raises(DatasetError, match=r"3 of the dataset's 8 samples have no global label.*>= 9"):
        check_split(5, 0.1, "case22loop", dropped=3)


def test_every_sample_infeasible(built, cache_copy, monkeypatch):
    """No sample solvable: a DatasetError with the count and IPOPT's statuses, not a KeyError."""
    cache, root = cache_copy
    for p in root.glob("shard-*.parquet"):
        p.unlink()
    nlp = labelling._context(built.spec)["acopf"]
    orig = nlp.solve
    monkeypatch.setattr(nlp, "solve", lambda pd_=None, qd_=None, start="flat", options=None, seed=None, outage=None:
                        orig(pd_, qd_, start=start, options=dict(options or {}, max_iter=1), seed=seed, outage=outage))
    with pytest.raises(DatasetError) as exc:
        build_dataset(built.spec, cache_dir=cache, n_jobs=1, progress=False)
    msg = str(exc.value)
    assert f"all {N} samples failed" in msg and f"Maximum_Iterations_Exceeded: {N}" in msg
    assert "data.sampler.variation=0.01" in msg


def test_training_set_without_any_global_is_a_dataset_error(built, no_global):
    smp, sol = no_global
    with pytest.raises(DatasetError, match=r"all 3 samples failed.*Maximum_Iterations_Exceeded: 3"):
        training_set(_labelled(built, smp, sol), 0.0)


def test_need_local_with_single_optimum(tmp_path, monkeypatch):
    """case39 has one optimum: asked for local labels, the build stops after discovery, before any
    labelling, saying so with the number of starts tried."""
    monkeypatch.setattr(sharding, "process_shard", lambda *a, **k: pytest.fail("labelled"))
    spec = DatasetSpec(load_case("39"), n_samples=10, shard_size=10, certificate=False, lagrangian_variants=(),
                       discovery={"seed": 0, "n_gaussian": 2, "n_uniform": 2, "windings": [], "n_pairs": 0})
    with pytest.raises(DatasetError, match=r"single optimum at nominal load .*discovery tried 5 starts.*"
                                           r"local_frac > 0 cannot be served.*data\.discovery\.max_rounds.*acopfbench\.discover"):
        build_dataset(spec, cache_dir=tmp_path, n_jobs=1, progress=False, need_local=True)


def test_need_local_with_two_optima(built, monkeypatch):
    _no_work(monkeypatch)
    ds = build_dataset(built.spec, cache_dir=built.cache, n_jobs=1, progress=False, need_local=True)
    assert ds.n_branches == 2



@pytest.mark.slow  # a test of about 5 s: in make test-slow, so that make test stays under 3 min
def test_discovery_starts_are_shared_by_the_datasets_of_a_network(tmp_path):
    """Two datasets of one network that differ in their sampler share discovery's per-start
    results (the cache folder beside them): the second reads every start and finds the same optima."""
    net = load_case("22")
    a = build_dataset(DatasetSpec(net, n_samples=4, shard_size=4, certificate=False), cache_dir=tmp_path, n_jobs=1)
    starts = sorted((tmp_path / dataset.DISCOVERY_CACHE).glob("*.npz"))
    assert starts
    b = build_dataset(DatasetSpec(net, n_samples=4, shard_size=4, certificate=False, variation=0.02),
                      cache_dir=tmp_path, n_jobs=1)
    assert a.path != b.path
    assert sorted((tmp_path / dataset.DISCOVERY_CACHE).glob("*.npz")) == starts  # nothing new: all read
    ia, ib = (json.loads((Path(d.path) / "branches.json").read_text()) for d in (a, b))
    assert [o["objective"] for o in ia["optima"]] == [o["objective"] for o in ib["optima"]]
    assert ib["cached"] == ib["starts"] > 0


@pytest.mark.parametrize("where", ["file_in_path", "name_too_long"])
def test_a_cache_folder_that_cannot_be_created_names_why_and_another_folder(tmp_path, where):
    """The error names the part of the path that stops the folder (a file in it, a name too long)
    and points to another cache folder, not to a repair command that would fail the same way."""
    (tmp_path / "afile").write_text("x")
    cache = tmp_path / "afile" / "sub" if where == "file_in_path" else tmp_path / ("x" * 300)
    with pytest.raises(CacheIntegrityError) as exc:
        build_dataset(DatasetSpec(load_case("22"), n_samples=4), cache_dir=cache)
    msg = str(exc.value)
    assert ("afile is a file, not a folder" if where == "file_in_path" else "too long for the file system") in msg
    assert "data.cache_dir=<folder>" in msg and f"data.cache_dir={cache}" not in msg
    assert (tmp_path / "afile").read_text() == "x"
