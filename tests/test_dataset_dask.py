"""The Dask backend of :func:`acopfbench.data.dataset.build_dataset` against the local (loky) one: the
same small 22-bus dataset labelled on a two-worker ``distributed.LocalCluster`` and by two local
processes holds the same solutions (objectives, voltages, labels; only IPOPT's timings differ)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from acopfbench.grid.cases import load_case
from acopfbench.data.dataset import build_dataset
from acopfbench.data.spec import DatasetSpec

distributed = pytest.importorskip("distributed")

pytestmark = pytest.mark.slow  # a two-worker LocalCluster and two builds (make test-slow)


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  env={"OMP_NUM_THREADS": "1"}) as c:
        yield c


@pytest.fixture(scope="module")
def both(cluster, tmp_path_factory):
    net = load_case("22")
    # 3 shards: on 2 loky processes the third is labelled in two parts (acopfbench.data.sharding), on dask whole
    spec = DatasetSpec(net, n_samples=30, shard_size=10, certificate=True, lagrangian_variants=("faithful",))
    ds_dask = build_dataset(spec, cache_dir=tmp_path_factory.mktemp("dask"), backend="dask",
                            scheduler_address=cluster.scheduler_address, progress=False)
    from distributed.client import _get_global_client
    leftover = _get_global_client()
    if leftover is not None:  # see test_dask_build_closes_its_client; closed before the cluster goes
        leftover.close()
    ds_loky = build_dataset(spec, cache_dir=tmp_path_factory.mktemp("loky"), backend="loky", n_jobs=2,
                            progress=False)
    return ds_dask, ds_loky, leftover


def test_dask_and_loky_builds_agree(both):
    a, b, _ = both
    assert a.meta["key"] == b.meta["key"]
    assert a.samples["sample"].tolist() == b.samples["sample"].tolist() == list(range(30))
    sa, sb = a.solutions, b.solutions
    assert len(sa) == len(sb) == 60
    for col in ("sample", "branch", "status", "label", "attempt"):
        assert sa[col].tolist() == sb[col].tolist(), col
    assert (sa.status == "ok").all()
    np.testing.assert_allclose(sa.objective.to_numpy(), sb.objective.to_numpy(), rtol=1e-10)
    for col in ("vm", "va", "pg", "lag_faithful_vm", "lag_faithful_va"):
        np.testing.assert_allclose(np.stack(sa[col]), np.stack(sb[col]), atol=1e-9, err_msg=col)
    assert a.samples.global_branch.tolist() == b.samples.global_branch.tolist()
    np.testing.assert_allclose(a.samples.lower_bound.to_numpy(), b.samples.lower_bound.to_numpy(), rtol=1e-9)
    assert a.summary()["certified"] == b.summary()["certified"]


def test_dask_workers_did_the_labelling(cluster, both):
    """The shards were labelled on the cluster's workers (each built its models once)."""
    from distributed import Client
    with Client(cluster.scheduler_address) as c:
        ctx_keys = c.run(lambda: list(__import__("acopfbench.data.labelling", fromlist=["_CONTEXT"])._CONTEXT))
    assert len(ctx_keys) == 2
    assert any(keys == [both[0].meta["key"]] for keys in ctx_keys.values())


def test_dask_build_closes_its_client(both):
    assert both[2] is None


def test_the_build_registered_the_one_thread_plugin(cluster, both):
    """The build's client set up :class:`acopfbench.data.dask_plugin.OneThreadPerWorker` on every
    worker (a cluster's workers do not inherit the building process's environment)."""
    from distributed import Client
    with Client(cluster.scheduler_address) as c:
        seen = c.run(lambda dask_worker: ("acopfbench-one-thread" in dask_worker.plugins,
                                          os.environ.get("OMP_NUM_THREADS")))
    assert len(seen) == 2 and all(v == (True, "1") for v in seen.values()), seen


def test_the_plugin_keeps_a_workers_own_setting(monkeypatch):
    from acopfbench.data.dask_plugin import OneThreadPerWorker
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    OneThreadPerWorker().setup(None)
    assert os.environ["OMP_NUM_THREADS"] == "1"
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    OneThreadPerWorker().setup(None)
    assert os.environ["OMP_NUM_THREADS"] == "2"
