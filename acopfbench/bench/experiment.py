"""One run: network -> labelled dataset -> training set -> method -> harness -> metrics.

:func:`run` takes the composed configuration (see :mod:`acopfbench.app.schema`) and a run directory,
and writes there ``metrics.json``, ``instances.parquet`` (one row per test load), the training
curves (``curves.csv``) and the trained weights (``weights.pt``).  Tracking is left to the caller.

With ``data.test_sampler`` the method trains on the dataset's training split as without it, and is
evaluated on the test loads' own dataset (another load sampler: out of distribution,
:func:`acopfbench.bench.run_data.get_ood_dataset`).  The context then says so: ``test_sampler`` is
that dataset's sampler content (``kind``, its parameters, ``seed``; None for an in-distribution
run), ``test_dataset_key`` its key, ``test_dataset_summary`` its counts.

With ``data/topology=n-1`` (or ``n-1-gen``) each sample has one element out
(:mod:`acopfbench.data.topology`): a method that neither takes the topology nor needs none is
refused before the network is read (:func:`acopfbench.learning.methods.registry.check_topology`),
the context's ACOPF takes the statuses as parameters, every test load is solved under its own
outage, and the context's ``topology`` is the dataset's topology content (``{"kind": "fixed"}``
for a fixed one).
"""

from __future__ import annotations

import contextlib
import json
import logging
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from acopfbench.core.versions import __version__
from acopfbench.opf.acopf import ACOPF, ACOPF_IPOPT_OPTIONS
from acopfbench.bench.settings import check_run
from acopfbench.learning.train_config import TrainConfig
from acopfbench.bench.run_data import get_dataset, get_ood_dataset, local_shortfall, run_network
from acopfbench.data.trainset import out_of_distribution, training_set
from acopfbench.bench.harness import evaluate
from acopfbench.learning.methods import Context, Method, get_method
from acopfbench.learning.methods.registry import check_topology
from acopfbench.bench.contract import TimeLimit, calling, check_prediction, describe, inputs_only, method_params, no_ipopt
from acopfbench.bench.metrics import compute
from acopfbench.learning.models import History
from acopfbench.core.progress import emit_metrics, still_running

log = logging.getLogger(__name__)


def _curves(info: dict) -> pd.DataFrame:
    rows = []
    for name, h in (info.get("curves") or {}).items():
        if isinstance(h, History):
            for e, tl in enumerate(h.train_loss):
                rows.append({"model": name, "epoch": e, "train_loss": tl,
                             "val_loss": h.val_loss[e] if e < len(h.val_loss) else np.nan})
    return pd.DataFrame(rows)


@dataclass
class RunOutcome:
    """What a run returns: its metrics (``metrics.json``; keys in :data:`acopfbench.bench.metrics.KEYS`)
    and its context (``context.json``: network, dataset, training set, IPOPT options, version)."""

    metrics: dict
    context: dict


def run(cfg, run_dir: str | Path, progress: bool | None = None) -> dict:
    """Execute one configured run; returns its metrics (also written to ``metrics.json``)."""
    return run_job(cfg, run_dir, progress).metrics


def run_job(cfg, run_dir: str | Path, progress: bool | None = None) -> RunOutcome:
    """Execute one configured run: network -> dataset -> training set -> method -> harness ->
    metrics, every result written to ``run_dir``."""
    progress = sys.stderr.isatty() if progress is None else progress
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    check_run(cfg)  # every value, before the case is read (at once where the entry point checked it)
    name = str(cfg.method.name)
    cls = get_method(name)  # an unknown method or a broken plugin fails before any dataset is built
    params = method_params(cls, name, OmegaConf.to_container(cfg.method, resolve=True))
    check_topology(cls, name, str((cfg.data.get("topology") or {}).get("name", "fixed")))  # a plugin's class, too
    net = run_network(cfg)
    log.info("network %s: %d buses, %d generators, %d branches%s", net.name, net.n_bus, net.n_gen, net.n_branch,
             f"; modifications {net.modifications}" if net.modifications else "")
    spec, ds = get_dataset(cfg, net, progress=progress)
    emit_metrics({"time.dataset_s": ds.build_time_s})
    ts = training_set(ds, float(cfg.local_frac), seed=int(cfg.seed), test_frac=float(cfg.data.test_frac),
                      local_choice=cfg.data.local_choice, local_shortfall=local_shortfall(cfg, ds),
                      keep_infeasible=bool(cfg.data.get("keep_infeasible", False)))
    ood = get_ood_dataset(cfg, net, spec, progress=progress)  # None: the test split is the dataset's own
    if ood is not None:
        ts = out_of_distribution(ts, ood[1], keep_infeasible=bool(cfg.data.get("keep_infeasible", False)))
    topology = ds.meta["content"].get("topology") or {"kind": "fixed"}
    ctx = Context(net=net, acopf=ACOPF(net, outages=topology["kind"] != "fixed"), seed=int(cfg.seed),
                  train=TrainConfig.from_cfg(cfg.model, cfg.seed), ipopt_options=dict(cfg.solver.ipopt or {}),
                  topology=str(topology["kind"]))
    method = calling(name, "its constructor", cls, params, ctx)
    method.name = name  # the run's name for it (a plugin's class may not set one)
    info, pred, train_time, predict_wall = fit_predict(method, name, ts, timeout_s=cfg.method.get("timeout_s"))
    df = evaluate(method, ts.test, ctx, pred, baselines=tuple(cfg.solver.baselines), progress=progress)
    summary = ds.summary()
    metrics = _run_metrics(compute(df, method.kind), info, {
        "train_time_s": train_time,
        "n_train": ts.info["n_train"], "n_local_train": ts.n_local,
        "local_frac_achieved": ts.info["local_frac_achieved"],
        "dataset_samples": summary["n_samples"], "dataset_branches": summary["n_branches"],
        "dataset_certified_share": summary.get("certified_share", np.nan),
        "dataset_build_time_s": ds.build_time_s,
        "run_time_s": time.perf_counter() - t_start, "predict_wall_time_s": predict_wall,
    })
    context = {"case": net.name, "modifications": net.modifications, "network_fingerprint": net.fingerprint(),
               "dataset_key": ds.meta.get("key", spec.key()), "dataset_path": ds.path,
               "dataset_source": cfg.data.get("source") or "cache", "dataset_summary": summary, "training_set": ts.info,
               "ipopt_options": {**ACOPF_IPOPT_OPTIONS, **ctx.ipopt_options}, "package_version": __version__,
               "n_samples": len(ds.samples), "variation": ds.meta["content"]["sampler"].get("variation"),
               "sampler": ds.meta["content"]["sampler"], "topology": topology,
               "samples_infeasible": int((ds.samples.get("status", pd.Series(dtype=str)) == "infeasible").sum()),
               "samples_multiple_optima": int((ds.samples.n_ok >= 2).sum()),
               **ood_context(ood)}
    _write_results(run_dir, df, info, method.models, metrics, context)
    return RunOutcome(metrics, context)


def ood_context(ood) -> dict:
    """The context's keys of the test loads' own dataset (``data.test_sampler``): ``test_sampler``
    (its sampler content: ``kind``, parameters, ``seed``) and ``test_dataset_key``, both None for an
    in-distribution run; with one, also ``test_dataset_path``, ``test_dataset_summary`` and
    ``test_dataset_build_time_s``."""
    if ood is None:
        return {"test_sampler": None, "test_dataset_key": None}
    test_spec, test_ds = ood
    return {"test_sampler": test_ds.meta["content"]["sampler"],
            "test_dataset_key": test_ds.meta.get("key", test_spec.key()), "test_dataset_path": test_ds.path,
            "test_dataset_summary": test_ds.summary(), "test_dataset_build_time_s": test_ds.build_time_s}


def fit_predict(method: Method, name: str, ts, timeout_s: float | None = None) -> tuple[dict, object, float, float]:
    """``fit`` on the training set, then ``predict`` on the test loads (without their labels and
    without IPOPT, unless the method is an oracle), each under the contract's checks
    (:mod:`acopfbench.bench.contract`), the two together within ``timeout_s`` seconds
    (``method.timeout_s``; None: no limit), each logging that it is still running every
    ``ACOPFBENCH_PROGRESS_INTERVAL`` seconds: (training info, prediction, training s, predict's wall s)."""
    limit = TimeLimit(name, timeout_s)
    note = "" if timeout_s is None else f" (method.timeout_s={float(timeout_s):g} s for fit and predict)"
    t0 = time.perf_counter()
    with still_running(f"fit {name}", log, note=note):
        info = calling(name, "fit", method.fit, ts.train, limit=limit)
    info = {} if info is None else info
    if not isinstance(info, dict):
        from acopfbench.core.errors import MethodContractError
        raise MethodContractError(f"method {describe(name)} broke the contract: fit returned {type(info).__name__}, "
                                  "expected a dict (its training info) or None")
    train_time = time.perf_counter() - t0
    emit_metrics({"time.train_s": train_time})
    test = ts.test if method.oracle else inputs_only(ts.test)
    t0 = time.perf_counter()
    with contextlib.nullcontext() if method.oracle else no_ipopt(name, "predict"):
        with still_running(f"predict {name}", log, note=note):
            pred = calling(name, "predict", method.predict, test, limit=limit)
    predict_wall = time.perf_counter() - t0
    check_prediction(name, pred, len(ts.test), method.ctx.acopf)
    return info, pred, train_time, predict_wall


def _run_metrics(metrics: dict, info: dict, run_keys: dict) -> dict:
    """The harness's metrics, the run's own keys and the numbers of the training info
    (``train_<key>``), numpy scalars as Python floats."""
    metrics = {**metrics, **run_keys}
    for k, v in info.items():
        if k != "curves" and isinstance(v, (int, float, np.integer, np.floating)):
            metrics[f"train_{k}"] = float(v)
    return {k: (float(v) if isinstance(v, (np.floating, np.integer)) else v) for k, v in metrics.items()}


def _write_results(run_dir: Path, df: pd.DataFrame, info: dict, models: dict, metrics: dict, context: dict) -> None:
    """``instances.parquet``, ``curves.csv``, ``weights.pt``, ``metrics.json`` and ``context.json``."""
    df.to_parquet(run_dir / "instances.parquet", index=False)
    curves = _curves(info)
    if len(curves):
        curves.to_csv(run_dir / "curves.csv", index=False)
    if models:
        import torch
        torch.save({k: m.state_dict() for k, m in models.items() if hasattr(m, "state_dict")},
                   run_dir / "weights.pt")
    (run_dir / "metrics.json").write_text(json.dumps(_clean(metrics), indent=2, sort_keys=True))
    (run_dir / "context.json").write_text(json.dumps(_clean(context), indent=2, sort_keys=True, default=str))


def _clean(obj):
    """NaN/inf -> None so that the JSON is standard."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj
