"""Pool workers keep their cached models: joblib's loky pool restarts a worker whose resident
memory grew by more than its leak limit (300 MB) after its first task, which in a dataset build
only rebuilds the worker's models; a task that calls
:func:`acopfbench.core.threads.keep_worker_models` keeps its worker."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

pytestmark = pytest.mark.slow  # about 10 s of worker starts and the pool's once-a-second memory check

_KEPT: list = []  # in the worker: what its tasks keep (as a model cache would)


def _grow(mb: int, keep: bool) -> int:
    if keep:
        from acopfbench.core.threads import keep_worker_models
        keep_worker_models()
    _KEPT.append(np.ones(mb * 2**20 // 8))  # written, so resident
    time.sleep(1.1)  # loky checks a worker's memory at most once a second, after a task
    return os.getpid()


def _worker_pids(keep: bool, calls: int = 3) -> set[int]:
    """The pids of the two workers that ran ``calls`` rounds of two tasks (n_jobs=1 would run
    them here, not in the pool)."""
    from joblib import Parallel, delayed
    pids: set[int] = set()
    for _ in range(calls):
        pids.update(Parallel(n_jobs=2, backend="loky")(delayed(_grow)(350, keep) for _ in range(2)))
    return pids


@pytest.fixture
def fresh_pool():
    from joblib.externals.loky import get_reusable_executor
    get_reusable_executor().shutdown(wait=True)
    yield
    get_reusable_executor().shutdown(wait=True)  # no worker left holding the arrays


def test_a_worker_that_keeps_its_models_is_not_restarted(fresh_pool):
    without = _worker_pids(keep=False)
    if len(without) <= 2:
        pytest.skip("this joblib's loky pool no longer restarts a growing worker: keep_worker_models has nothing to do")
    from joblib.externals.loky import get_reusable_executor
    get_reusable_executor().shutdown(wait=True)
    kept = _worker_pids(keep=True)
    assert len(kept) <= 2, f"workers were restarted although their tasks called keep_worker_models: pids {sorted(kept)}"
