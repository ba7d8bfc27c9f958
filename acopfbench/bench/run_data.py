"""The network and dataset of one run, from its composed configuration: the dataset's settings
(the ``data`` group, else the network's ``case_defaults``), its :class:`DatasetSpec`, and the
dataset built or read from the cache, or read from an exported folder (``data.source``), and, with
``data.test_sampler``, the test loads' own dataset (:func:`ood_spec`, :func:`get_ood_dataset`: the
same network and labelling, another load sampler).  No torch here, so the dataset tools
(``build_data``, ``export``) start without it.

With ``data.source`` the folder decides the network, its modifications and the dataset's settings
(:func:`adopt_source`): a ``case``, ``modify`` or ``data.*`` setting the user gave that disagrees
with the folder is refused (:class:`ConfigError`); those not given take the folder's values, so
that the run's name, its ``config.yaml`` and its MLflow params name the folder's network and
dataset.  ``data.source_sha256`` pins the folder (the SHA-256 of its ``SHA256SUMS``).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import re
from pathlib import Path

from acopfbench.bench.settings import check_size, data_sampler, data_topology
from acopfbench.data.loadability import resolve
from acopfbench.data.samplers import UniformPerBus
from acopfbench.core.errors import ConfigError, DatasetError, InputError
from acopfbench.data.checks import certificate_choice
from acopfbench.data.dataset import build_dataset
from acopfbench.data.spec import DatasetSpec
from acopfbench.discovery.settings import DiscoverySettings
from acopfbench.grid.cases import load_case
from acopfbench.grid.modify import apply_modifications, normalise

log = logging.getLogger(__name__)


def case_settings(cfg, net) -> dict:
    """Dataset size, load samplers (the dataset's and the test loads' own, ``data.test_sampler``, None
    where null) and Lagrangian solve of this run: the ``data`` group where set, otherwise the
    network's ``case_defaults`` (the paper's sizes), otherwise ``other_case_defaults`` (all in
    ``conf/config.yaml``)."""
    defaults = cfg.case_defaults.get(net.modified_from or net.name) or cfg.other_case_defaults
    n = cfg.data.n_samples if cfg.data.n_samples is not None else defaults.n_samples
    solve = cfg.data.get("lagrangian_solve")
    solve = solve if solve is not None else defaults.get("lagrangian_solve", "flat")
    sampler = data_sampler(cfg.data, variation=float(defaults.variation))
    test_sampler = data_sampler(cfg.data, variation=float(defaults.variation), which="test_sampler")
    return {"n_samples": int(n), "sampler": sampler, "lagrangian_solve": str(solve),
            "variation": getattr(sampler, "variation", None), "test_sampler": test_sampler,
            "topology": data_topology(cfg.data)}


#: Random starts per sample of a wide sampler's dataset where ``data.random_starts`` is null: 0, so
#: every nominal optimum's continuation and the flat start.  Measured under glocal 0.8-1.2 (README
#: "Load samplers"): 6 random starts on each of 30 samples of case22loop, case39 and case118mod found
#: no optimum that the continuations and the flat start had not (0 of 540 starts), at about a third
#: of a 118-bus build's solver time.  The paper's sampler keeps the continuation labelling.
WIDE_RANDOM_STARTS = 0


def random_starts(cfg, sampler, topology=None) -> int | None:
    """``data.random_starts``; where null, None (continuation only) for the paper's sampler on a fixed
    topology and :data:`WIDE_RANDOM_STARTS` for the others, whose loads (or networks, under an
    outage) move far enough for optima to appear, so every sample is labelled from every start and
    has its ``status`` (ok, infeasible, failed)."""
    k = cfg.data.get("random_starts")
    if k is not None:
        return int(k)
    fixed = topology is None or not topology.varies
    return None if isinstance(sampler, UniformPerBus) and fixed else WIDE_RANDOM_STARTS


def local_shortfall(cfg, ds) -> str:
    """``data.local_shortfall``; where null, ``shrink`` for a dataset of the paper's sampler (every
    committed result) and ``keep`` for a wide sampler's (:data:`acopfbench.data.checks.LOCAL_SHORTFALL`)."""
    v = cfg.data.get("local_shortfall")
    if v is not None:
        return str(v)
    name = (ds.meta.get("content", {}).get("sampler") or {}).get("name", "uniform_per_bus")
    return "shrink" if name == "uniform_per_bus" else "keep"


def method_needs(cfg) -> dict:
    """What the run's method needs of the dataset beyond the labels, as its class says
    (:meth:`acopfbench.learning.methods.base.Method.dataset_needs`, given the parameters it is built
    with): ``{"lagrangian_variants": [...]}`` or nothing.  The class is imported (a built-in's
    module imports no torch)."""
    from omegaconf import OmegaConf

    from acopfbench.learning.methods.registry import get_method
    group = OmegaConf.to_container(cfg.method, resolve=True) if OmegaConf.is_config(cfg.method) else dict(cfg.method)
    cls = get_method(str(group.get("name")))
    return dict(cls.dataset_needs(cls.resolve_params(group)) or {})


def dataset_spec(cfg, net) -> DatasetSpec:
    s = case_settings(cfg, net)
    check_size(s["n_samples"], float(cfg.data.test_frac))  # the case's resolved size (the rest: check_run)
    disc = DiscoverySettings.from_dict(dict(cfg.data.discovery)).as_dict()  # escalation keys only where not default
    variants = list(cfg.data.lagrangian_variants)
    for v in method_needs(cfg).get("lagrangian_variants", ()):
        if v not in variants:
            variants.append(v)  # the targets this method trains on (cached per variant, computed on demand)
    topology = s["topology"]
    if topology.varies and variants:
        log.info("data.topology=%s: no Lagrangian targets (%s): the partial Lagrangian takes no topology yet",
                 topology.name, ", ".join(variants))
        variants = []
    from acopfbench.data.dataset import default_cache_dir
    sampler, solved = resolve(s["sampler"], net, cache_dir=cfg.data.cache_dir or default_cache_dir())
    if solved:
        log.info("data.sampler.u=max_feasible: u* = %.6g for %s (%d ACOPF trials)", solved["u_star"], net.name,
                 len(solved["trials"]))
    return DatasetSpec(net=net, n_samples=s["n_samples"], sampler=sampler, seed=int(cfg.data.seed),
                       lagrangian_variants=tuple(variants), certificate=cfg.data.certificate,
                       discovery=disc, shard_size=int(cfg.data.shard_size),
                       lagrangian_solve=s["lagrangian_solve"], random_starts=random_starts(cfg, sampler, topology),
                       topology=topology)


#: The test loads of ``data.test_sampler`` are drawn with seed ``data.seed + OOD_SEED_OFFSET``, a
#: stream apart from the training loads' (``data.seed``): with the same seed, test sample k would be
#: the dataset's sample k (under the same sampler) or a function of its draws (under another).
OOD_SEED_OFFSET = 1


def ood_spec(cfg, net, spec: DatasetSpec | None = None) -> DatasetSpec | None:
    """The spec of the test loads' own dataset, where ``data.test_sampler`` is set (None where null):
    the run's ``spec`` (:func:`dataset_spec`: network, solver options, certificate, discovery, shard
    size) with the test sampler (u* resolved; its refusals name ``data.test_sampler``), the seed
    ``data.seed + OOD_SEED_OFFSET``, ``round(data.test_frac * n_samples)`` samples (``n_samples`` the
    run's resolved size, as many loads as the split would test), the test sampler's own
    ``random_starts`` default and no Lagrangian variant (the targets are training targets, and the
    labels' key does not cover them).  Its key is the labels' key of that content, as any dataset's."""
    s = case_settings(cfg, net)
    if s["test_sampler"] is None:
        return None
    spec = spec if spec is not None else dataset_spec(cfg, net)
    from acopfbench.data.dataset import default_cache_dir
    sampler, solved = resolve(s["test_sampler"], net, cache_dir=cfg.data.cache_dir or default_cache_dir(),
                              key="data.test_sampler")
    if solved:
        log.info("data.test_sampler.u=max_feasible: u* = %.6g for %s (%d ACOPF trials)", solved["u_star"], net.name,
                 len(solved["trials"]))
    return dataclasses.replace(spec, sampler=sampler, seed=spec.seed + OOD_SEED_OFFSET,
                               n_samples=int(round(float(cfg.data.test_frac) * s["n_samples"])),
                               lagrangian_variants=(), random_starts=random_starts(cfg, sampler, spec.topology))


#: ``data.*`` settings whose default (null) means "the case's default": set whenever not null.
NULL_DEFAULT = ("data.n_samples", "data.lagrangian_solve", "data.random_starts")


def source_pin(cfg) -> str | None:
    """``data.source_sha256`` (64 hex digits, lower case) or None; :class:`ConfigError` for any
    other value, or for a pin without ``data.source``."""
    pin = cfg.data.get("source_sha256")
    if pin is None or pin == "":
        return None
    if not cfg.data.get("source"):
        raise ConfigError(f"data.source_sha256={pin}: pins an exported folder's SHA256SUMS; give the folder "
                          f"too (data.source=<folder>)")
    if not re.fullmatch(r"[0-9a-fA-F]{64}", str(pin)):
        raise ConfigError(f"data.source_sha256={pin!r}: expected the 64 hex digits acopfbench-export printed as "
                          f"sha256sums_sha256 (quote it if it has no letter)")
    return str(pin).lower()


def _source_folder(cfg):
    from acopfbench.data.folder import ExportedFolder
    source = str(cfg.data.source)
    path = Path(source)
    if not path.is_dir():
        raise ConfigError(f"data.source={source}: {'not a folder' if path.exists() else 'no such folder'}; give "
                          f"the folder acopfbench-export wrote (export.dir)")
    return ExportedFolder(path)


def _folder_settings(info: dict) -> dict:
    """The ``data.*`` values of the folder's dataset (its ``dataset.json``)."""
    content = info.get("content") or {}
    sampler = content.get("sampler") or {}
    solves = {(v or {}).get("solve", {}).get("kind", "flat") for v in (info.get("variants") or {}).values()}
    out = {"data.n_samples": int(info["n_samples"]), "data.sampler": folder_sampler(sampler),
           "data.seed": int(sampler["seed"]), "data.certificate": content.get("certificate"),
           "data.random_starts": (content.get("label_starts") or {}).get("random"),
           "data.shard_size": int(content["shard_size"]),
           "data.topology": {"name": str((content.get("topology") or {}).get("kind", "fixed"))},
           "data.discovery": dataclasses.asdict(DiscoverySettings.from_dict(content.get("discovery") or {}))}
    if len(solves) == 1:
        out["data.lagrangian_solve"] = solves.pop()
    return out


def folder_sampler(content: dict) -> dict:
    """The ``data.sampler`` setting of a folder's recorded sampler content (a profile's series is the
    folder's ``load_profile.csv``, its ``file`` set where the folder is read)."""
    out = {"name": content["kind"], **{k: v for k, v in content.items() if k not in ("kind", "seed", "profile_sha256")}}
    return out


def _sampler_value(cfg, folder_value: dict) -> dict:
    """The run's ``data.sampler`` as :func:`folder_sampler` writes it (a null variation of the
    paper's sampler taken as the folder's, the profile's file left out: its values are compared)."""
    from omegaconf import OmegaConf
    d = OmegaConf.to_container(cfg.data.sampler, resolve=True)
    if d.get("name", "uniform_per_bus") == "uniform_per_bus" and d.get("variation") is None:
        d["variation"] = folder_value.get("variation")
    sampler = data_sampler(OmegaConf.create({"sampler": d}))
    return folder_sampler(sampler.content(0))


def _run_value(cfg, key: str, folder_value=None):
    from omegaconf import OmegaConf
    if key == "data.sampler":
        return _sampler_value(cfg, folder_value)
    value = OmegaConf.select(cfg, key)
    if key == "data.discovery":
        return dataclasses.asdict(DiscoverySettings.from_dict(dict(value)))
    if key == "data.certificate":
        return certificate_choice(value)
    if key == "data.topology":
        return {"name": data_topology(cfg.data).name}
    return value


def check_source(cfg, given=()):
    """With ``data.source``: the folder (:class:`~acopfbench.data.folder.ExportedFolder`, its
    ``dataset.json`` read, nothing verified yet) and the data settings of its dataset, after
    refusing (:class:`ConfigError`, one line) a ``case``/``modify`` that is not the folder's network
    or a ``data.*`` setting that is not its dataset's: each counts as set when ``given`` (the command
    line's keys) names it, or, for ``modify`` and the keys of :data:`NULL_DEFAULT`, when it is not
    empty.  Checks ``data.source_sha256`` too.  Without ``data.source``: None (a pin alone is refused)."""
    if not cfg.data.get("source"):
        source_pin(cfg)  # a pin alone: refused
        return None
    folder = _source_folder(cfg)
    info, source, name = folder.info, cfg.data.source, folder.info["case"]
    pin = source_pin(cfg)
    if pin is not None:  # the one file read before every other is hashed: its own digest, first
        folder.check_pin(pin, key="data.source_sha256")
    given = {str(k).split("=", 1)[0].lstrip("+~") for k in given}
    case_given, mods = "case" in given, normalise(cfg.get("modify"))
    if case_given or mods:
        net = apply_modifications(load_case(cfg.case), mods)
        if net.fingerprint() != (info.get("network") or {}).get("fingerprint"):
            what = " ".join([*([f"case={cfg.case}"] if case_given else []), *([f"modify={mods}"] if mods else [])])
            fix = "drop case= and modify=" if case_given and mods else (
                f"drop case= or set case={name}" if case_given else "drop modify=")
            raise ConfigError(f"{what}: the exported folder {source} holds network {name} (its modifications "
                              f"applied), not {net.name}; with data.source the network is the folder's: {fix}")
    try:
        folder_values = _folder_settings(info)
    except (KeyError, TypeError, ValueError, AttributeError, InputError):
        raise DatasetError(f"{folder.root}/dataset.json: no complete record of the dataset's settings (n_samples, "
                           f"content.sampler, content.shard_size, content.discovery)") from None
    given = {g.replace("/", ".") for g in given}  # data/sampler=glocal selects data.sampler
    for key, want in folder_values.items():
        is_set = key in given or any(g.startswith(key + ".") for g in given)
        if key == "data.sampler" and want.get("name") == "profile":
            want = {k: v for k, v in want.items() if k != "file"}
        have = _run_value(cfg, key, want) if is_set or key != "data.sampler" else None
        is_set = is_set or (key in NULL_DEFAULT and have is not None)
        if is_set and have != want:
            shown = (f"{key}={have}", f"{key}={want}") if key != "data.discovery" else \
                ("data.discovery.*", "other discovery settings")
            raise ConfigError(f"{shown[0]}: the exported folder {source} was built with {shown[1]}; with data.source "
                              f"the dataset is the folder's: drop {key}=")
    return folder, folder_values


def adopt_source(cfg, given=()) -> None:
    """With ``data.source``: :func:`check_source`, then ``case`` (where not given), ``modify`` and
    the data settings set to the folder's, so that the run's name, ``config.yaml`` and MLflow params
    are the folder's network and dataset."""
    from omegaconf import OmegaConf, open_dict, read_write
    found = check_source(cfg, given)
    if found is None:
        return
    folder, folder_values = found
    given = {str(k).split("=", 1)[0].lstrip("+~") for k in given}
    with read_write(cfg), open_dict(cfg):
        if "case" not in given:
            cfg.case = str(folder.info["case"])
            cfg.modify = []
        for key, want in folder_values.items():
            if key == "data.sampler":  # the folder's sampler, whole (a profile reads the folder's series)
                cfg.data.sampler = {**want, **({"file": str(folder.root / "load_profile.csv")}
                                               if want.get("name") == "profile" else {})}
            elif isinstance(want, dict):  # a structured group (data.discovery): key by key
                for k, v in want.items():
                    OmegaConf.select(cfg, key)[k] = v
            else:
                node, leaf = key.rsplit(".", 1)
                OmegaConf.select(cfg, node)[leaf] = want


def run_network(cfg):
    """The run's network: the exported folder's network file with ``data.source`` (the case it
    was solved on; read after the folder is verified, and refused where ``case``/``modify`` or the
    data settings say otherwise, :func:`adopt_source`), else ``case`` with the modifications
    ``modify`` applied."""
    source = cfg.data.get("source")
    if source:
        from acopfbench.data.imported import read_network
        folder, _ = check_source(cfg)
        return read_network(folder, sha256=source_pin(cfg))
    source_pin(cfg)
    return apply_modifications(load_case(cfg.case), cfg.get("modify"))


def get_dataset(cfg, net, progress=None):
    """(spec, dataset) of the run: built or read from the cache, or with ``data.source`` read from
    an exported folder (:func:`acopfbench.data.imported.read_exported`; the spec then holds the
    run's settings, the dataset's own key is ``ds.meta["key"]``)."""
    spec = dataset_spec(cfg, net)
    if cfg.data.get("source"):
        from acopfbench.data.imported import read_exported
        ds = read_exported(cfg.data.source, variants=spec.lagrangian_variants, net=net, sha256=source_pin(cfg))
        log.info("dataset %s: %d samples read from the exported folder %s (key %s) in %.1f s", net.name,
                 len(ds.samples), cfg.data.source, ds.meta["key"], ds.build_time_s)
        return spec, ds
    return spec, _build(cfg, spec, "dataset", progress, need_local=float(cfg.get("local_frac", 0.0)) > 0)


def get_ood_dataset(cfg, net, spec: DatasetSpec, progress=None):
    """(test spec, test dataset) of ``data.test_sampler`` (:func:`ood_spec`), None where it
    is null: built or read from the cache by the same path as the run's dataset
    (:func:`acopfbench.data.dataset.build_dataset`: the same starts, certificate and sample status),
    also with ``data.source`` (the test loads' dataset is the cache's, on the folder's network)."""
    test_spec = ood_spec(cfg, net, spec)
    if test_spec is None:
        return None
    return test_spec, _build(cfg, test_spec, "test dataset (data.test_sampler)", progress, need_local=False)


def _build(cfg, spec: DatasetSpec, what: str, progress, need_local: bool):
    cache = cfg.data.cache_dir or None
    log.info("%s %s: key %s, %d samples, sampler %s: building or reading from the cache %s", what, spec.net.name,
             spec.key(), spec.n_samples, json.dumps(spec.load_sampler.content(spec.seed)),
             cache or "runs/datasets (or $ACOPFBENCH_CACHE)")
    ds = build_dataset(spec, cache_dir=cache, n_jobs=int(cfg.parallel.n_jobs), backend=cfg.parallel.backend,
                       scheduler_address=cfg.parallel.scheduler_address or None, progress=progress,
                       need_local=need_local)
    log.info("%s %s ready in %.1f s at %s: %s", what, spec.net.name, ds.build_time_s, ds.path, ds.summary())
    return ds
