"""One run: network -> labelled dataset -> training set -> method -> harness -> metrics.

:func:`run` takes the composed configuration (see :mod:`acopfbench.config`) and a run directory,
and writes there ``metrics.json``, ``instances.parquet`` (one row per test load), the training
curves (``curves.csv``) and the trained weights (``weights.pt``).  Tracking is left to the caller.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from . import __version__
from .acopf import ACOPF, DEFAULT_IPOPT_OPTIONS
from .cases import load_case
from .config import check_run_settings
from .dataset import DatasetSpec, build_dataset, training_set
from .harness import evaluate
from .methods import Context, get_method
from .metrics import compute
from .models import History, TrainConfig
from .progress import emit_metrics

log = logging.getLogger(__name__)


def case_settings(cfg, net) -> dict:
    """Dataset size and load variation of this run: the ``data`` group where set, otherwise the
    per-case defaults of ``case_defaults`` (the paper's sizes), otherwise generic ones."""
    defaults = dict((cfg.get("case_defaults") or {}).get(net.name, {}) or {})
    n = cfg.data.n_samples if cfg.data.n_samples is not None else defaults.get("n_samples", 1000)
    var = cfg.data.variation if cfg.data.variation is not None else defaults.get("variation", 0.01)
    return {"n_samples": int(n), "variation": float(var)}


def dataset_spec(cfg, net) -> DatasetSpec:
    s = case_settings(cfg, net)
    check_run_settings(cfg, s["n_samples"])
    disc = dict(cfg.data.discovery)
    disc["windings"] = list(disc.get("windings", [1]))
    variants = list(cfg.data.lagrangian_variants)
    mv = cfg.method.get("variant")
    if mv and cfg.method.name in ("lagrangian", "lagrangian_relabel") and mv not in variants:
        variants.append(mv)  # the targets this method trains on (cached per variant, computed on demand)
    return DatasetSpec(net=net, n_samples=s["n_samples"], variation=s["variation"], seed=int(cfg.data.seed),
                       lagrangian_variants=tuple(variants), certificate=bool(cfg.data.certificate),
                       discovery=disc, shard_size=int(cfg.data.shard_size))


def get_dataset(cfg, net, progress=None):
    spec = dataset_spec(cfg, net)
    cache = cfg.data.cache_dir or None
    log.info("dataset %s: key %s, %d samples, variation %g: building or reading from the cache %s", net.name,
             spec.key(), spec.n_samples, spec.variation, cache or "runs/datasets (or $ACOPFBENCH_CACHE)")
    ds = build_dataset(spec, cache_dir=cache, n_jobs=int(cfg.parallel.n_jobs), backend=cfg.parallel.backend,
                       scheduler_address=cfg.parallel.scheduler_address or None, progress=progress,
                       need_local=float(cfg.get("local_frac", 0.0)) > 0)
    log.info("dataset %s ready in %.1f s at %s: %s", net.name, ds.build_time_s, ds.path, ds.summary())
    return spec, ds


def _curves(info: dict) -> pd.DataFrame:
    rows = []
    for name, h in (info.get("curves") or {}).items():
        if isinstance(h, History):
            for e, tl in enumerate(h.train_loss):
                rows.append({"model": name, "epoch": e, "train_loss": tl,
                             "val_loss": h.val_loss[e] if e < len(h.val_loss) else np.nan})
    return pd.DataFrame(rows)


def run(cfg, run_dir: str | Path, progress: bool | None = None) -> dict:
    """Execute one configured run; returns its metrics (also written to ``metrics.json``)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    progress = sys.stderr.isatty() if progress is None else progress
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    check_run_settings(cfg)  # before the case is read or any dataset is built
    net = load_case(cfg.case)
    log.info("network %s: %d buses, %d generators, %d branches", net.name, net.n_bus, net.n_gen, net.n_branch)
    spec, ds = get_dataset(cfg, net, progress=progress)
    emit_metrics({"time.dataset_s": ds.build_time_s})
    ts = training_set(ds, float(cfg.local_frac), seed=int(cfg.seed), test_frac=float(cfg.data.test_frac),
                      local_choice=cfg.data.local_choice)
    model_cfg = TrainConfig(**{k: (tuple(v) if k == "hidden" else v) for k, v in dict(cfg.model).items()})
    model_cfg.seed = int(cfg.seed)
    ipopt = dict(cfg.solver.ipopt or {})
    ctx = Context(net=net, acopf=ACOPF(net), seed=int(cfg.seed), train=model_cfg, ipopt_options=ipopt)
    params = {k: v for k, v in dict(cfg.method).items() if k != "name" and v is not None}
    method = get_method(cfg.method.name)(params, ctx)
    t0 = time.perf_counter()
    info = method.fit(ts.train)
    train_time = time.perf_counter() - t0
    emit_metrics({"time.train_s": train_time})
    pred = method.predict(ts.test)
    df = evaluate(method, ts.test, ctx, pred, baselines=tuple(cfg.solver.baselines), progress=progress)
    metrics = compute(df, method.uses_ipopt)
    summary = ds.summary()
    metrics.update({
        "train_time_s": train_time,
        "n_train": ts.info["n_train"], "n_local_train": ts.n_local,
        "dataset_samples": summary["n_samples"], "dataset_branches": summary["n_branches"],
        "dataset_certified_share": summary.get("certified_share", np.nan),
        "dataset_build_time_s": ds.build_time_s,
        "run_time_s": time.perf_counter() - t_start,
    })
    for k, v in info.items():
        if k != "curves" and isinstance(v, (int, float, np.integer, np.floating)):
            metrics[f"train_{k}"] = float(v)
    metrics = {k: (float(v) if isinstance(v, (np.floating, np.integer)) else v) for k, v in metrics.items()}
    df.to_parquet(run_dir / "instances.parquet", index=False)
    curves = _curves(info)
    if len(curves):
        curves.to_csv(run_dir / "curves.csv", index=False)
    if method.models:
        import torch
        torch.save({k: m.state_dict() for k, m in method.models.items() if hasattr(m, "state_dict")},
                   run_dir / "weights.pt")
    context = {"case": net.name, "network_fingerprint": net.fingerprint(), "dataset_key": spec.key(),
               "dataset_path": ds.path, "dataset_summary": summary, "training_set": ts.info,
               "ipopt_options": {**DEFAULT_IPOPT_OPTIONS, **ipopt}, "package_version": __version__,
               "n_samples": spec.n_samples, "variation": spec.variation}
    (run_dir / "metrics.json").write_text(json.dumps(_clean(metrics), indent=2, sort_keys=True))
    (run_dir / "context.json").write_text(json.dumps(_clean(context), indent=2, sort_keys=True, default=str))
    return metrics


def _clean(obj):
    """NaN/inf -> None so that the JSON is standard."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj
