"""The Dask worker initialiser of a dataset build on a cluster: one solver thread per worker
process (:mod:`acopfbench.core.threads`), set when the build's client registers the plugin, before
the worker's first task imports casadi (a module of its own, importing only ``distributed`` and
:mod:`acopfbench.core.threads`, so that a worker unpickling the plugin loads nothing else).
Imported only where a Dask client is made (:func:`acopfbench.data.sharding.label_shards`)."""

from __future__ import annotations

from distributed.diagnostics.plugin import WorkerPlugin

from acopfbench.core.threads import one_thread_per_process


class OneThreadPerWorker(WorkerPlugin):
    """On each worker of the cluster (those there now and those that join later):
    ``OMP_NUM_THREADS=1`` unless the worker's environment sets it."""

    name = "acopfbench-one-thread"
    idempotent = True  # registered by every build: set up once per worker

    def setup(self, worker) -> None:
        one_thread_per_process()
