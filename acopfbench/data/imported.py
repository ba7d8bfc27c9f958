"""An exported dataset folder read back as a :class:`~acopfbench.data.dataset.LabelledDataset`
(``data.source=<folder>``): the same samples, solutions (Lagrangian targets included), nominal
branches and content meta as the cache it was exported from, so that a run trains and evaluates
on it exactly as on the cache (no cache, no rebuild).

The folder is verified first (``SHA256SUMS``); the split columns the export adds (``split``,
``draw``, element statuses) are dropped and the rows put back in the cache's order (samples by
sample, solutions by sample and branch), so that :func:`~acopfbench.data.trainset.training_set`
draws the same training and test sets."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from acopfbench.core.errors import DatasetError
from acopfbench.data.dataset import LabelledDataset
from acopfbench.data.folder import ExportedFolder
from acopfbench.data.labelling import Branch

#: Columns the export adds to the cache's tables.
EXPORT_ONLY = {"samples": ("split", "draw", "br_status", "gen_status"), "solutions": ("split",)}


def read_network(folder: ExportedFolder):
    """The folder's network file as a :class:`~acopfbench.grid.network.Network` named by the card's
    case; :class:`DatasetError` when its fingerprint is not the recorded one."""
    from acopfbench.grid.network import read_network as read
    net = read(folder.root / folder.info["network"]["file"])
    net.name = folder.info["case"]
    if net.fingerprint() != folder.info["network"]["fingerprint"]:
        raise DatasetError(f"{folder.root}: the network file's fingerprint differs from dataset.json's")
    return net


def read_exported(root: str | Path, variants=(), net=None) -> LabelledDataset:
    """The labelled dataset of the exported folder ``root``; ``variants``: the Lagrangian variants
    the caller needs (:class:`DatasetError` naming those the folder lacks); ``net``: the run's
    network, which must be the folder's (same fingerprint)."""
    t0 = time.perf_counter()
    folder = ExportedFolder(root)
    folder.verify()
    info = folder.info
    missing = [v for v in variants if v not in info.get("variants", {})]
    if missing:
        raise DatasetError(f"{root}: the exported dataset has no Lagrangian targets of variant(s) {', '.join(missing)} "
                           f"(it holds {', '.join(info.get('variants', {})) or 'none'}); export a dataset built with "
                           f"data.lagrangian_variants=[...,{','.join(missing)}]")
    if net is not None and net.fingerprint() != info["network"]["fingerprint"]:
        raise DatasetError(f"{root}: exported from network {info['case']} (fingerprint "
                           f"{info['network']['fingerprint'][:12]}), not the run's {net.name} ({net.fingerprint()[:12]}): "
                           f"run with the folder's network")
    samples = folder.frame("samples").drop(columns=list(EXPORT_ONLY["samples"]))
    samples = samples.sort_values("sample", kind="stable").reset_index(drop=True)
    sol = folder.frame("solutions").drop(columns=list(EXPORT_ONLY["solutions"]))
    sol = sol.sort_values(["sample", "branch"], kind="stable").reset_index(drop=True)
    br = folder.frame("branches").sort_values("branch")
    branches = [Branch(index=int(r.branch), objective=float(r.objective), found_by=str(r.found_by),
                       x=np.asarray(r.x, float), lam_x=np.asarray(r.lam_x, float), lam_g=np.asarray(r.lam_g, float))
                for r in br.itertuples()]
    meta = {"content": info["content"], "created": info["created"], "key": info["key"],
            "n_samples": int(len(samples)), "variants": info.get("variants", {}),
            "software": (info.get("software") or {}).get("build"), "source": "exported folder"}
    ds = LabelledDataset(samples=samples, solutions=sol, meta=meta, branches=branches, path=str(folder.root))
    ds.build_time_s = time.perf_counter() - t0
    ds.require_global()
    return ds
