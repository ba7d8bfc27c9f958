"""One solver thread per process: IPOPT's MUMPS gains nothing from OpenMP threads here, and the
suite runs one IPOPT per process (parallel work is processes, never threads).

:data:`THREAD_VARS` names the variables that set a process's BLAS/OpenMP threads; the first of
them is set here, once, for the whole package (``acopfbench/__init__.py`` calls
:func:`one_thread_per_process` at import, before casadi or numpy start a thread pool), and for
child processes by :func:`one_thread_env`.  Worker processes of a pool also keep their cached
models (:func:`keep_worker_models`).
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
