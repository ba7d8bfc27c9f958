"""One solver thread per process: IPOPT's MUMPS gains nothing from OpenMP threads here, and the
suite runs one IPOPT per process (parallel work is processes, never threads).

:data:`THREAD_VARS` names the variables that set a process's BLAS/OpenMP threads; the first of
them is set here, once, for the whole package (``acopfbench/__init__.py`` calls
:func:`one_thread_per_process` at import, before casadi or numpy start a thread pool), and for
child processes by :func:`one_thread_env`.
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
