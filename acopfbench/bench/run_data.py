"""The network and dataset of one run, from its composed configuration: the dataset's settings
(the ``data`` group, else the network's ``case_defaults``), its :class:`DatasetSpec`, and the
dataset built or read from the cache, or read from an exported folder (``data.source``).  No torch
here, so the dataset tools (``build_data``, ``export``) start without it.
"""

from __future__ import annotations

import logging

from acopfbench.bench.settings import check_run_settings
from acopfbench.data.dataset import DatasetSpec, build_dataset
from acopfbench.discovery.search import DiscoverySettings
from acopfbench.grid.cases import load_case
from acopfbench.grid.modify import apply_modifications

log = logging.getLogger(__name__)


def case_settings(cfg, net) -> dict:
    """Dataset size, load variation and Lagrangian solve of this run: the ``data`` group where set, otherwise the
    network's ``case_defaults`` (the paper's sizes), otherwise ``other_case_defaults`` (all in
    ``conf/config.yaml``)."""
    defaults = cfg.case_defaults.get(net.modified_from or net.name) or cfg.other_case_defaults
    n = cfg.data.n_samples if cfg.data.n_samples is not None else defaults.n_samples
    var = cfg.data.variation if cfg.data.variation is not None else defaults.variation
    solve = cfg.data.get("lagrangian_solve")
    solve = solve if solve is not None else defaults.get("lagrangian_solve", "flat")
    return {"n_samples": int(n), "variation": float(var), "lagrangian_solve": str(solve)}


def dataset_spec(cfg, net) -> DatasetSpec:
    s = case_settings(cfg, net)
    check_run_settings(cfg, s["n_samples"])
    disc = DiscoverySettings.from_dict(dict(cfg.data.discovery)).as_dict()  # escalation keys only where not default
    variants = list(cfg.data.lagrangian_variants)
    mv = cfg.method.get("variant")
    if mv and cfg.method.name in ("lagrangian", "lagrangian_relabel") and mv not in variants:
        variants.append(mv)  # the targets this method trains on (cached per variant, computed on demand)
    return DatasetSpec(net=net, n_samples=s["n_samples"], variation=s["variation"], seed=int(cfg.data.seed),
                       lagrangian_variants=tuple(variants), certificate=cfg.data.certificate,
                       discovery=disc, shard_size=int(cfg.data.shard_size),
                       lagrangian_solve=s["lagrangian_solve"])


def run_network(cfg):
    """The run's network: the exported folder's network file with ``data.source`` (the case it
    was solved on), else ``case`` with the modifications ``modify`` applied."""
    source = cfg.data.get("source")
    if source:
        from acopfbench.data.folder import ExportedFolder
        from acopfbench.data.imported import read_network
        return read_network(ExportedFolder(source))
    return apply_modifications(load_case(cfg.case), cfg.get("modify"))


def get_dataset(cfg, net, progress=None):
    """(spec, dataset) of the run: built or read from the cache, or with ``data.source`` read from
    an exported folder (:func:`acopfbench.data.imported.read_exported`; the spec then holds the
    run's settings, the dataset's own key is ``ds.meta["key"]``)."""
    spec = dataset_spec(cfg, net)
    if cfg.data.get("source"):
        from acopfbench.data.imported import read_exported
        ds = read_exported(cfg.data.source, variants=spec.lagrangian_variants, net=net)
        log.info("dataset %s: %d samples read from the exported folder %s (key %s) in %.1f s", net.name,
                 len(ds.samples), cfg.data.source, ds.meta["key"], ds.build_time_s)
        return spec, ds
    cache = cfg.data.cache_dir or None
    log.info("dataset %s: key %s, %d samples, variation %g: building or reading from the cache %s", net.name,
             spec.key(), spec.n_samples, spec.variation, cache or "runs/datasets (or $ACOPFBENCH_CACHE)")
    ds = build_dataset(spec, cache_dir=cache, n_jobs=int(cfg.parallel.n_jobs), backend=cfg.parallel.backend,
                       scheduler_address=cfg.parallel.scheduler_address or None, progress=progress,
                       need_local=float(cfg.get("local_frac", 0.0)) > 0)
    log.info("dataset %s ready in %.1f s at %s: %s", net.name, ds.build_time_s, ds.path, ds.summary())
    return spec, ds
