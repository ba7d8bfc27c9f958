"""Labelling the shards in parallel (:func:`acopfbench.data.dataset.build_dataset`'s labelling step):
joblib's process pool (one IPOPT per process, one thread each) or a Dask cluster.

Shards are labelled whole, one per process, each written by its worker.  When the shards left do
not fill the last round (19 shards on 2 processes: the 19th), those of that round are split into
one part per process; each part labels its loads and computes their Lagrangian targets, and the
parent writes the shard once all its parts are in.  A load's labels do not depend on the other loads of its shard, so the
rows are those of the shard labelled whole (apart from the solver times).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import pandas as pd

from acopfbench.core.threads import keep_worker_models, one_thread_per_process
from acopfbench.data.labelling import Branch, label_samples
from acopfbench.data.targets import lagrangian_targets
from acopfbench.data.spec import DatasetSpec
from acopfbench.data.store import DatasetStore

log = logging.getLogger("acopfbench.data.dataset")  # the build's own log lines, whichever module writes them


def workers(backend: str, n_jobs: int) -> int:
    """How many processes label at once: ``n_jobs`` of the local process pool (-1: every core); 1
    where the pool is not local (dask: its workers are not known here)."""
    if backend == "dask":
        return 1
    if n_jobs < 0:
        from joblib import cpu_count
        return max(1, cpu_count() + 1 + n_jobs)
    return max(1, n_jobs)


def work_units(todo: list[int], store: DatasetStore, n_workers: int) -> list[tuple[int, int, int]]:
    """``(shard, part, parts)`` per unit of work.  Shards are labelled whole, except the last ones of
    an incomplete round (19 shards on 2 processes: the 19th), each split into ``n_workers`` parts, so
    that no process waits out the last shard alone.  A shard whose labels are already written is
    never split (only its missing Lagrangian targets are computed)."""
    q = len(todo) % n_workers if n_workers > 1 else 0
    split = {k for k in todo[len(todo) - q:] if not store.has_shard(k)} if q else set()
    units = [(k, 0, 1) for k in todo if k not in split]
    units += [(k, part, n_workers) for k in todo if k in split for part in range(n_workers)]
    return units


def part_indices(spec: DatasetSpec, shard: int, part: int = 0, parts: int = 1) -> np.ndarray:
    """The sample indices of part ``part`` of ``parts`` of a shard (the whole shard by default)."""
    lo = shard * spec.shard_size
    edges = np.linspace(0, spec.shard_size, parts + 1).round().astype(int)
    return np.arange(lo + edges[part], lo + edges[part + 1])


def label_part(spec: DatasetSpec, branches: list[Branch], shard: int, part: int, parts: int):
    """Worker entry: label part ``part`` of ``parts`` of a shard and compute its Lagrangian
    targets; returns ``(shard, part, parts, (samples, solutions, {variant: targets}))`` for the
    parent to write the shard once all its parts are in (each load's labels do not depend on the
    other loads of its shard: the parts give the rows the whole shard would)."""
    keep_worker_models()
    samples, sols = label_samples(spec, branches, part_indices(spec, shard, part, parts))
    targets = {v: lagrangian_targets(spec, sols, samples, v, branches) for v in spec.lagrangian_variants}
    return shard, part, parts, (samples, sols, targets)


def write_parts(spec: DatasetSpec, store: DatasetStore, shard: int, parts: list[tuple]) -> None:
    """Write a shard labelled in parts: its label files, then each variant's targets."""
    def cat(frames):
        return pd.concat(frames, ignore_index=True)
    samples, sols = cat([p[0] for p in parts]), cat([p[1] for p in parts])
    store.write_shard(shard, samples, sols)
    for v in spec.lagrangian_variants:
        store.write_frame(cat([p[2][v] for p in parts]), store.variant_path(shard, v, spec.variant_key(v)),
                          {"variant": spec.variant_content(v)})


def label_shards(spec, branches, todo, root, n_jobs, backend, scheduler_address, progress) -> None:
    """Label the shards ``todo`` of the dataset folder ``root`` in ``n_jobs`` processes (``backend``
    loky) or on a Dask cluster, with a progress bar over their loads."""
    from joblib import Parallel, delayed, parallel_config

    one_thread_per_process(force=True)  # the workers' setting: joblib hands it to loky's, a local cluster inherits it
    from acopfbench.core.progress import Progress

    bar = Progress(len(todo) * spec.shard_size, desc=f"label {spec.net.name}", unit="load", logger=log,
                   bar=progress)
    cfg = {"backend": backend, "n_jobs": n_jobs}
    client = None
    if backend == "dask":
        from dask.distributed import Client
        from acopfbench.data.dask_plugin import OneThreadPerWorker
        # no address: a local cluster, n_jobs worker processes of one thread (-1: Dask's choice)
        local = {"n_workers": n_jobs, "threads_per_worker": 1} if n_jobs > 0 else {}
        client = Client(scheduler_address) if scheduler_address else Client(processes=True, **local)
        client.register_plugin(OneThreadPerWorker())  # workers of a cluster do not inherit this environment
        cfg = {"backend": "dask", "n_jobs": n_jobs}
    store = DatasetStore(Path(root))
    units = work_units(todo, store, workers(backend, n_jobs))
    pieces: dict[int, dict[int, tuple]] = {}
    try:
        with parallel_config(**cfg):
            jobs = (delayed(process_shard)(spec, branches, k, str(root)) if parts == 1
                    else delayed(label_part)(spec, branches, k, part, parts) for k, part, parts in units)
            for out in Parallel(return_as="generator_unordered")(jobs):
                if len(out) == 3:  # a whole shard, written by its worker
                    bar.update(out[1])
                    continue
                k, part, parts, frames = out
                bar.update(len(frames[0]))
                pieces.setdefault(k, {})[part] = frames
                if len(pieces[k]) == parts:
                    done = pieces.pop(k)
                    write_parts(spec, store, k, [done[i] for i in range(parts)])
    finally:
        bar.close()
        if client is not None:
            client.close()


def process_shard(spec: DatasetSpec, branches: list[Branch], shard: int, store_dir: str):
    """Worker entry: label one shard (unless its label files verify) and add its Lagrangian-target
    files that do not verify, each written atomically and recorded in the manifest; returns
    (shard, n_samples, seconds)."""
    keep_worker_models()
    t0 = time.perf_counter()
    store = DatasetStore(Path(store_dir))
    idx = part_indices(spec, shard)
    if store.has_shard(shard):
        samples, sols = store.read([shard])
    else:
        samples, sols = label_samples(spec, branches, idx)
        store.write_shard(shard, samples, sols)
    for v in spec.lagrangian_variants:
        vkey = spec.variant_key(v)
        if not store.has_variant(shard, v, vkey):
            store.write_frame(lagrangian_targets(spec, sols, samples, v, branches), store.variant_path(shard, v, vkey),
                              {"variant": spec.variant_content(v)})
    return shard, len(idx), time.perf_counter() - t0
