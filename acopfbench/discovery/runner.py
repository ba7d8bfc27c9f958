"""Running the discovery's tasks: in parallel (joblib, one ACOPF built per worker process) and
resumably (a cache folder of per-start results).

Each task's outcome travels as a :class:`Record` (IPOPT's status, the point, its multipliers,
iterations, time, options), is written to ``<cache>/<digest>.npz`` when a cache folder is given,
and becomes a :class:`~acopfbench.opf.acopf.SolveResult` in the calling process through the ACOPF's
own reading of an IPOPT answer, so a cached start is judged (objective, feasibility, success)
exactly as a fresh one.  The digest covers the network's fingerprint, the IPOPT options, the loads,
and the task (strategy, index, seed, kind, its start angles and reference points).
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from acopfbench.opf.acopf import ACOPF, SolveResult
from acopfbench.opf.start import Start
from acopfbench.discovery.strategies import STRATEGY_VERSIONS, Task, run_task
from acopfbench.core.errors import CacheIntegrityError
from acopfbench.core.threads import keep_worker_models
from acopfbench.opf.nlp import IpoptOutcome

CHUNKS_PER_WORKER = 16
_ACOPF: dict[str, ACOPF] = {}  # per-process models (workers), by network fingerprint and options


@dataclass
class Record:
    status: str
    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    iterations: int
    solve_time_s: float
    kind: str
    options: dict

    @classmethod
    def of(cls, res: SolveResult) -> "Record":
        return cls(res.status, res.x, res.lam_x, res.lam_g, res.iterations, res.solve_time_s, res.start,
                   {k: v for k, v in res.options.items()})


def _options_json(options: dict) -> str:
    return json.dumps(options, sort_keys=True, default=str)


def task_digest(nlp: ACOPF, task: Task, pd, qd) -> str:
    h = hashlib.sha256()
    h.update(json.dumps({"network": nlp.net.fingerprint(), "options": _options_json(nlp.default_options),
                         "task": [task.strategy, task.index, task.seed, task.kind] + ([list(task.toggle)] if task.toggle else []),
                         "version": STRATEGY_VERSIONS.get(task.strategy, 1)}, sort_keys=True).encode())
    for arr in (pd, qd, task.va if task.va is not None else (), *task.refs):
        h.update(np.ascontiguousarray(np.asarray(arr, float)).tobytes())
        h.update(b"|")
    return h.hexdigest()[:24]


def to_result(nlp: ACOPF, rec: Record, pd, qd) -> SolveResult:
    """The record judged as :meth:`ACOPF.solve` judges IPOPT's answer (success, objective, violation)."""
    x = np.asarray(rec.x, float)
    out = IpoptOutcome(status=rec.status, converged=rec.status in nlp.success_statuses, x=x,
                       lam_x=np.asarray(rec.lam_x, float), lam_g=np.asarray(rec.lam_g, float), f=float("nan"),
                       finite=bool(np.all(np.isfinite(x))), iterations=int(rec.iterations),
                       solve_time_s=float(rec.solve_time_s))
    return nlp.result(out, pd, qd, Start(rec.kind, x), dict(rec.options))


def _write(path: Path, rec: Record) -> None:
    meta = json.dumps({"status": rec.status, "iterations": rec.iterations, "solve_time_s": rec.solve_time_s,
                       "kind": rec.kind, "options": rec.options}, default=str)
    tmp = path.with_name(path.name + f".tmp{os.getpid()}.npz")
    np.savez(tmp, x=rec.x, lam_x=rec.lam_x, lam_g=rec.lam_g, meta=np.array(meta))
    os.replace(tmp, path)


def _read(path: Path) -> Record:
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            return Record(meta["status"], z["x"], z["lam_x"], z["lam_g"], meta["iterations"], meta["solve_time_s"],
                          meta["kind"], meta["options"])
    except Exception as exc:  # noqa: BLE001  (any unreadable file: name it)
        raise CacheIntegrityError(f"{path}: unreadable discovery cache entry ({type(exc).__name__}: {exc}); "
                                  f"delete it to recompute that start") from None


def _worker(net, options: dict, tasks: list[Task], pd, qd) -> list[Record]:
    keep_worker_models()
    key = net.fingerprint() + _options_json(options)
    nlp = _ACOPF.get(key)
    if nlp is None:
        nlp = _ACOPF[key] = ACOPF(net, options=options)
    return [Record.of(run_task(nlp, t, pd, qd)) for t in tasks]


def run_tasks(nlp: ACOPF, tasks: list[Task], pd, qd, n_jobs: int = 1, cache: str | Path | None = None,
              on_done=None) -> list[tuple[SolveResult, bool]]:
    """Solve ``tasks`` (in ``n_jobs`` processes; 1: here, on ``nlp``), reading from and writing to the
    ``cache`` folder; returns ``(result, from_cache)`` per task, in task order.  ``on_done(n)`` is
    called as results arrive (for a progress bar)."""
    out: list[tuple[SolveResult, bool] | None] = [None] * len(tasks)
    folder = Path(cache) if cache is not None else None
    todo = []
    for i, t in enumerate(tasks):
        path = folder / f"{task_digest(nlp, t, pd, qd)}.npz" if folder is not None else None
        if path is not None and path.is_file():
            out[i] = (to_result(nlp, _read(path), pd, qd), True)
        else:
            todo.append((i, t, path))
    if on_done and len(todo) < len(tasks):
        on_done(len(tasks) - len(todo))
    if folder is not None:
        folder.mkdir(parents=True, exist_ok=True)

    def done(i, path, rec):
        if path is not None:
            _write(path, rec)
        out[i] = (to_result(nlp, rec, pd, qd), False)
        if on_done:
            on_done(1)

    if n_jobs == 1 or len(todo) <= 1:
        for i, t, path in todo:
            done(i, path, Record.of(run_task(nlp, t, pd, qd)))
    else:
        from joblib import Parallel, cpu_count, delayed

        from acopfbench.core.threads import one_thread_per_process
        one_thread_per_process()  # loky's workers inherit it: one IPOPT thread each, as in the entry points
        workers = cpu_count() if n_jobs < 0 else n_jobs
        # small chunks (a few starts each): a failing start takes seconds, so a round ends within
        # about one chunk's time of its last start on every worker instead of one worker finishing
        # a long chunk alone (the chunking does not change any start or its result)
        n_chunks = min(len(todo), CHUNKS_PER_WORKER * workers)
        chunks = [todo[k::n_chunks] for k in range(n_chunks)]
        par = Parallel(n_jobs=workers, backend="loky", return_as="generator")
        for chunk, recs in zip(chunks, par(delayed(_worker)(nlp.net, nlp.default_options, [t for _, t, _ in c], pd, qd)
                                           for c in chunks)):
            for (i, _, path), rec in zip(chunk, recs):
                done(i, path, rec)
    return out  # type: ignore[return-value]
