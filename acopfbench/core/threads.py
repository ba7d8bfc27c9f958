"""One solver thread per process: IPOPT's MUMPS gains nothing from OpenMP threads here, and the
suite runs one IPOPT per process (parallel work is processes, never threads).

:data:`THREAD_VARS` names the variables that set a process's BLAS/OpenMP threads; the first of
them, ``OMP_NUM_THREADS``, is set to 1 (unless the user set it) by :func:`one_thread_per_process`.
Importing acopfbench sets nothing: the settings are made where a process starts its work.

* **Entry points** call it first thing: the console scripts and ``python -m`` mains of
  :mod:`acopfbench.app` (``acopfbench.app.main.cli`` and the Hydra task function ``main``, which
  a launcher's worker process runs; ``solve``, ``discover``, ``build_data``, ``export``,
  ``report``, ``atlas``, ``main_job``) and so ``python -m acopfbench`` and the short
  ``python -m acopfbench.<command>`` modules.  It must come *before* the libraries that read the
  variable are loaded, since each reads it once, when it is loaded: CasADi's IPOPT plugin with
  MUMPS and its OpenBLAS (loaded at the first ``nlpsol``; set it before ``import casadi`` to be
  safe), numpy's BLAS (at ``import numpy``) and torch's intra-op thread pool (its default thread
  count, at ``import torch``).  The app modules import none of them at module level, so the call
  at the top of ``main`` is in time; a script of one's own sets ``OMP_NUM_THREADS=1`` in its
  environment or before its first import (as ``benchmarks/*.py`` do).
* **Child processes** get :func:`one_thread_env` (``main_job``'s sweep, IPOPT's banner).
* **Worker processes**: the dataset build's loky pool inherits it from its parent, which forces
  it there (``one_thread_per_process(force=True)`` in :func:`acopfbench.data.sharding.label_shards`;
  joblib hands the parent's ``OMP_NUM_THREADS`` to each worker); the discovery's pool
  (:mod:`acopfbench.discovery.runner`) inherits the entry point's; a Dask worker runs
  :class:`acopfbench.data.dask_plugin.OneThreadPerWorker` when the build's client registers it,
  before its first task imports casadi.  Worker processes also keep their cached models
  (:func:`keep_worker_models`).
"""

from __future__ import annotations

import os

THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def one_thread_per_process(force: bool = False) -> None:
    """Set the OpenMP thread count of this process to 1, unless the user set it (``force``: always,
    in worker processes that must not oversubscribe the cores)."""
    if force:
        os.environ[THREAD_VARS[0]] = "1"
    else:
        os.environ.setdefault(THREAD_VARS[0], "1")


def one_thread_env() -> dict:
    """``os.environ`` for a child process with one OpenMP thread."""
    return {**os.environ, THREAD_VARS[0]: "1"}


#: How far a worker process's resident memory may grow past its size after its first task before
#: joblib's loky pool restarts it as leaking (loky's own default is 300 MB).  The workers keep one
#: model set per network on purpose (the ACOPF, the discovery's solvers, the certificate, the
#: partial Lagrangian: peaks of 416-422 MB sampled in 118-bus builds), so such a restart only
#: rebuilds them, with loky's "A worker stopped ... memory leak" warning.
WORKER_MEMORY_GROWTH = 4 * 2**30


def keep_worker_models() -> None:
    """In a loky worker: let it keep its cached models (:data:`WORKER_MEMORY_GROWTH`).  Called at
    the start of each task function; loky reads the limit at every check, after each task."""
    try:
        from joblib.externals.loky import process_executor
    except ImportError:  # no joblib, or a layout without loky: nothing to change
        return
    limit = getattr(process_executor, "_MAX_MEMORY_LEAK_SIZE", None)
    if isinstance(limit, (int, float)) and limit < WORKER_MEMORY_GROWTH:
        process_executor._MAX_MEMORY_LEAK_SIZE = WORKER_MEMORY_GROWTH
