"""Labelled multi-solution datasets: every local optimum per sampled load, certified global labels.

This module is the build driver (:func:`build_dataset`) and the dataset it returns
(:class:`LabelledDataset`); the other concepts have modules of their own, imported from there:
what defines a dataset and its cache key (:mod:`acopfbench.data.spec`), the labelling
(:mod:`acopfbench.data.labelling`), the storage (:mod:`acopfbench.data.store`) and the training
sets (:mod:`acopfbench.data.trainset`); ``acopfbench.data`` names the main ones of each.

Pipeline for one network:

1. **Branches at nominal load**: :func:`acopfbench.discovery.search.discover` finds the distinct local
   optima at the nominal load; each is a solution *branch*, numbered by increasing cost.
2. **Load samples** (:func:`sample_loads`): per-bus uniform multiplicative variation, the same
   factor on Pd and Qd of a bus, ``factor_i ~ U(1 - variation, 1 + variation)``; sample ``k`` is
   drawn from ``numpy.random.default_rng([seed, k])``, so it is reproducible from (case, seed, k)
   whatever the dataset size or sharding.
3. **Labelling** each sample (:func:`label_samples`): every branch is tracked by continuation, a
   primal-dual warm start from its nominal optimum (falling back to a primal start at its nominal
   voltages; ``attempt`` records which; the nominal global branch also tries the flat start); a
   branch that fails, or whose solution coincides with a cheaper branch's (same objective and
   voltages, i.e. the branch vanished), is kept with that status.  A retry (primal or flat start)
   counts only when it reached its own branch's point, not another's (:func:`landed_on`; else
   ``landed_on_branch_<j>``).  When the nominal global branch is found, the cheapest successful
   branch is labelled ``global`` and the others ``local``; when it is not, no label of the sample
   is called global (``global_branch = -1``) and training sets skip the sample (counted in the
   summary).  For every successful branch the partial-Lagrangian minimiser at that solution's own
   multipliers is stored for each configured Lagrangian variant (the second network's target),
   minimised from the variant's fixed start (``data.lagrangian_solve=flat``) or by continuation
   from per-branch anchors (``continuation``, the 118-bus default; :func:`lagrangian_targets`).
4. **Certificate** (``data.certificate``): a rigorous lower bound per sample, proved from a
   conic relaxation's dual (:mod:`acopfbench.certify.certificate`; ``soc``, the default, or the chordal
   ``sdp``), ``gap = (f_global - f_lower) / f_global``; the global label is ``certified`` when
   ``gap <= 1e-4``; each local label carries its proven suboptimality (``bound_gap``,
   ``suboptimality_at_least``).  ``true`` is the legacy bound (IPOPT's primal objective of the SOC
   relaxation, not rigorous, ``cert_rigorous`` False).
5. **Storage** (:class:`acopfbench.data.store.DatasetStore`): Parquet shards of ``shard_size``
   consecutive samples under ``<cache>/<case>-<key>/``, each written to its writer's temporary name
   and renamed (atomic), with Parquet page checksums and its SHA-256 recorded in ``manifest.json``;
   every file is verified before it is used, and one that fails (altered, truncated, unknown to
   the manifest) is reported and rebuilt, or, in a read-only cache, refused with
   :class:`~acopfbench.core.errors.CacheIntegrityError`.  A build holds the folder's lock, so two builds
   of one dataset run one after the other and a rerun resumes at the first missing shard.  The key
   hashes everything that changes the content (network, sampler, solver options, relaxation,
   discovery settings, schema and package version, and a topology other than ``fixed``: one
   branch or generator out per sample, :mod:`acopfbench.data.topology`); the dataset size is not
   part of it, so a larger dataset reuses the shards of a smaller one.
6. **Parallel**: shards are labelled by one process per core through joblib (one IPOPT each,
   one thread each, :mod:`acopfbench.core.threads`), or on a Dask cluster through joblib's dask backend
   (``backend="dask"``, ``scheduler_address``).  The shards of an incomplete last round (19
   shards on 2 processes: the 19th) are labelled in parts, one per process, and written by the
   parent once all their parts are in (:mod:`acopfbench.data.sharding`): the rows are a whole shard's.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from acopfbench.data.spec import DatasetSpec
from acopfbench.discovery.search import discover
from acopfbench.discovery.settings import DiscoverySettings
from acopfbench.core.errors import CacheIntegrityError, DatasetError
from acopfbench.data.labelling import Branch, spec_acopf
from acopfbench.data.sharding import label_shards
from acopfbench.data.store import DatasetStore

__all__ = ["LabelledDataset", "build_dataset", "nominal_branches", "repair_command"]

log = logging.getLogger(__name__)


# ------------------------------------------------------------------------------------------------
# the dataset
# ------------------------------------------------------------------------------------------------

@dataclass
class LabelledDataset:
    """Samples (one row per load) and solutions (one row per sample and branch) of a dataset."""

    samples: pd.DataFrame
    solutions: pd.DataFrame
    meta: dict
    branches: list[Branch] = field(repr=False, default_factory=list)
    path: str = ""
    build_time_s: float = 0.0

    @property
    def n_branches(self) -> int:
        return len(self.branches)

    def summary(self) -> dict:
        """Counts of every outcome: samples, branch statuses, labels, certificates."""
        sol = self.solutions
        out = {"n_samples": int(len(self.samples)), "n_branches": self.n_branches,
               "branch_objectives_nominal": [b.objective for b in self.branches]}
        for b in range(self.n_branches):
            st = sol.loc[sol.branch == b, "status"]
            out[f"branch{b}_ok"] = int((st == "ok").sum())
            out[f"branch{b}_failed"] = int((st == "failed").sum())
            out[f"branch{b}_merged"] = int(st.str.startswith("merged").sum())
            out[f"branch{b}_landed"] = int(st.str.startswith("landed_on_branch").sum())
        out["samples_without_solution"] = int((self.samples.n_ok == 0).sum())
        out["samples_without_global"] = int((self.samples.global_branch < 0).sum())
        out["samples_with_all_branches"] = int((self.samples.n_ok == self.n_branches).sum())
        out["global_not_branch0"] = int((self.samples.global_branch > 0).sum())
        if "certified" in self.samples:
            out["certified"] = int(self.samples.certified.sum())
            out["certified_share"] = float(self.samples.certified.mean()) if len(self.samples) else float("nan")
            out["soc_failed"] = int(self.samples.lower_bound.isna().sum())  # no bound (historical name)
            if "cert_relaxation" in self.samples and len(self.samples):
                out["cert_relaxation"] = str(self.samples.cert_relaxation.iloc[0])
                out["cert_rigorous"] = bool(self.samples.cert_rigorous.all())
            out["gap_median"] = float(self.samples.gap.median())
            out["gap_max"] = float(self.samples.gap.max())
        for v in self.meta.get("variants", {}):
            col = f"lag_{v}_success"
            if col not in sol:
                continue
            ok = sol.status == "ok"
            out[f"lag_{v}_failed"] = int((ok & ~sol[col].astype(bool)).sum())
        return out

    def loads(self) -> tuple[np.ndarray, np.ndarray]:
        return np.stack(self.samples.pd.to_numpy()), np.stack(self.samples.qd.to_numpy())

    def require_global(self) -> None:
        """:class:`DatasetError` when no sample has a global label (every sample failed), with the
        outcome counts of the nominal global branch: IPOPT's status where it failed, the guard's
        status where a retry landed on another branch."""
        smp = self.samples
        if len(smp) and bool((smp.global_branch >= 0).any()):
            return
        g = self.solutions[self.solutions.branch == 0] if len(self.solutions) else self.solutions
        outcome = [ipopt if st == "failed" else st for st, ipopt in zip(g.get("status", []), g.get("ipopt_status", []))]
        counts = ", ".join(f"{k}: {n}" for k, n in Counter(outcome).most_common()) or "none"
        content = self.meta.get("content", {})
        var = content.get("sampler", {}).get("variation")
        raise DatasetError(
            f"{content.get('case', '?')}: all {len(smp)} samples failed: none has a solution of the nominal global "
            f"branch (branch 0 outcomes: {counts}), so no training or test set can be formed"
            f"{f'; the load variation data.sampler.variation={var} may be too wide for this network' if var else ''}"
            f" (dataset {self.path or '?'})")


#: The folder (beside the datasets, in the cache directory) of discovery's per-start results.
DISCOVERY_CACHE = "discovery"


def default_cache_dir() -> Path:
    return Path(os.environ.get("ACOPFBENCH_CACHE", Path.cwd() / "runs" / "datasets"))


def nominal_branches(spec: DatasetSpec, progress: bool = False, cache: Path | None = None) -> tuple[list[Branch], dict]:
    """The distinct optima at nominal load (discovery with the spec's settings) as branches.
    ``cache``: a folder of per-start results shared by every dataset (each start is keyed by the
    network, the IPOPT options, the start and the load, so datasets of one network that differ
    elsewhere reuse the same starts: :mod:`acopfbench.discovery.runner`)."""
    settings = DiscoverySettings.from_dict(spec.discovery)
    res = discover(spec.net, **settings.kwargs(), nlp=spec_acopf(spec), progress=progress, cache=cache)
    branches = [Branch(index=i, objective=o.objective, found_by=o.found_by, x=o.result.x, lam_x=o.result.lam_x,
                       lam_g=o.result.lam_g) for i, o in enumerate(res.optima)]
    info = res.to_dict()
    info["branches"] = [{"index": b.index, "objective": b.objective, "found_by": b.found_by} for b in branches]
    return branches, info


def _write_branches(store: DatasetStore, branches: list[Branch], info: dict) -> None:
    arrays = {}
    for b in branches:
        arrays[f"x{b.index}"], arrays[f"lam_x{b.index}"], arrays[f"lam_g{b.index}"] = b.x, b.lam_x, b.lam_g
    store.write_npz("branches.npz", arrays)
    store.write_json("branches.json", info)


def _read_branches(store: DatasetStore) -> tuple[list[Branch], dict]:
    info = store.read_json("branches.json")
    arr = store.read_npz("branches.npz")
    return [Branch(index=o["index"], objective=o["objective"], found_by=o["found_by"], x=arr[f"x{o['index']}"],
                   lam_x=arr[f"lam_x{o['index']}"], lam_g=arr[f"lam_g{o['index']}"]) for o in info["branches"]], info


def repair_command(spec: DatasetSpec, cache_dir: Path) -> str:
    """The ``build_data`` command that (re)builds this dataset in ``cache_dir``."""
    from acopfbench.grid.cases import valid_names
    default = DatasetSpec(spec.net)
    parts = [f"case={spec.net.name if spec.net.name in valid_names() else spec.net.source}",
             f"data.n_samples={spec.n_samples}"]
    smp = spec.load_sampler
    parts += [f"data/sampler={smp.name}"] if smp.name != "uniform_per_bus" else []
    parts += [f"data.sampler.{k}={json.dumps(v).replace(' ', '') if not isinstance(v, str) else v}"
              for k, v in smp.params().items() if v is not None]
    if spec.sample_topology.varies:
        parts.append(f"data/topology={spec.sample_topology.name}")
    if spec.random_starts is not None:
        parts.append(f"data.random_starts={spec.random_starts}")
    if spec.seed != default.seed:
        parts.append(f"data.seed={spec.seed}")
    if spec.shard_size != default.shard_size:
        parts.append(f"data.shard_size={spec.shard_size}")
    if spec.certificate != default.certificate:
        parts.append(f"data.certificate={str(spec.certificate).lower()}")
    if spec.lagrangian_solve != default.lagrangian_solve:
        parts.append(f"data.lagrangian_solve={spec.lagrangian_solve}")
    if tuple(spec.lagrangian_variants) != default.lagrangian_variants:
        parts.append(f"data.lagrangian_variants=[{','.join(spec.lagrangian_variants)}]")
    for k, v in spec.discovery.items():
        if default.discovery.get(k) != v:
            parts.append(f"data.discovery.{k}={json.dumps(v).replace(' ', '')}")
    return "python -m acopfbench.build_data " + " ".join(parts) + f" data.cache_dir={cache_dir}"


def _why_not_created(root: Path, exc: OSError) -> str:
    """Why ``root`` could not be created, naming the part of its path that stops it."""
    import errno
    if exc.errno == errno.ENAMETOOLONG:
        long = max(root.parts, key=len)
        return f"a name in the path is too long for the file system ({len(long.encode())} bytes: {long[:24]}...)"
    for parent in [root, *root.parents]:
        if parent.exists():
            if not parent.is_dir():
                return f"{parent} is a file, not a folder"
            break
    return exc.strerror or str(exc)


def build_dataset(spec: DatasetSpec, cache_dir: str | Path | None = None, n_jobs: int = -1,
                  backend: str = "loky", scheduler_address: str | None = None,
                  progress: bool | None = None, need_local: bool = False) -> LabelledDataset:
    """Build (or read from the cache, resuming missing shards) the labelled dataset of ``spec``.

    Every cached file is verified (manifest SHA-256, Parquet page checksums) before it is used; a
    file that fails is reported (a warning naming it) and rebuilt, or, when the dataset folder is
    not writable, :class:`CacheIntegrityError` names it and the command that repairs it.  The
    build holds the folder's lock (a second build of the same dataset waits for it).
    ``need_local``: the caller needs strictly local labels (``local_frac > 0``); a network with a
    single optimum at nominal load then raises :class:`DatasetError` before any labelling.  A
    dataset in which no sample has a global label raises :class:`DatasetError` with the counts."""
    t0 = time.perf_counter()
    progress = sys.stderr.isatty() if progress is None else progress
    cache_dir = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    root = cache_dir / f"{spec.net.name}-{spec.key()}"
    repair = repair_command(spec, cache_dir)
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CacheIntegrityError(f"{root}: the dataset folder is absent and cannot be created ({_why_not_created(root, exc)}); "
                                  f"choose a cache folder that can be created: data.cache_dir=<folder> (or "
                                  f"$ACOPFBENCH_CACHE), e.g. data.cache_dir=runs/datasets") from None
    store = DatasetStore(root)
    writable = store.writable()
    with store.locked(exclusive=writable):
        if writable:
            store.remove_stale_tmp()
        ds = _build_locked(spec, store, writable, repair, n_jobs, backend, scheduler_address, progress, need_local)
        if writable:
            store.compact_manifest()  # manifest.json alone lists every file of a finished build
    ds.build_time_s = time.perf_counter() - t0
    ds.require_global()
    return ds


@dataclass
class _CacheState:
    """What a build finds in the dataset folder: which files verify, which shards are to label."""

    meta_ok: bool
    branches_ok: bool
    todo: list[int]  # shards with a file that does not verify
    failed: list[tuple[Path, str]]  # files present but failing verification, with the reason


def _cache_state(spec: DatasetSpec, store: DatasetStore, n_shards: int, vkeys: dict[str, str]) -> _CacheState:
    """Verify every file the dataset needs (meta, branches, each shard's labels and variant targets)."""
    root = store.root
    failed: list[tuple[Path, str]] = []

    def verified(path: Path) -> bool:
        why = store.problem(path)
        if why not in (None, "missing"):
            failed.append((path, why))
        return why is None

    meta_ok = verified(root / "meta.json")
    branches_ok = all([verified(root / "branches.npz"), verified(root / "branches.json")])
    todo = [k for k in range(n_shards)
            if not all([verified(p) for p in store.shard_paths(k)]
                       + [verified(store.variant_path(k, v, vk)) for v, vk in vkeys.items()])]
    return _CacheState(meta_ok, branches_ok, todo, failed)


def _refuse_read_only(store: DatasetStore, state: _CacheState, vkeys: dict[str, str], repair: str) -> None:
    """:class:`CacheIntegrityError` naming (up to three of) the files a read-only folder lacks or
    holds damaged, and the command that repairs them."""
    root, todo = store.root, state.todo
    missing = [p for p in [root / "meta.json", root / "branches.npz", root / "branches.json"]
               + [p for k in todo for p in store.shard_paths(k)]
               + [store.variant_path(k, v, vk) for k in todo for v, vk in vkeys.items()]
               if not p.exists()]
    bad = [f"{p}: {why}" for p, why in state.failed] + [f"{p}: missing" for p in missing]
    if store.manifest_problem():
        bad.insert(0, f"{root / 'manifest.json'}: {store.manifest_problem()}")
    more = f" (and {len(bad) - 3} more)" if len(bad) > 3 else ""
    raise CacheIntegrityError(
        f"{'; '.join(bad[:3])}{more}. The dataset folder {root} is not writable, so the file(s) cannot be "
        f"rebuilt here; repair with `{repair}` run by a user who can write there (it rebuilds only the files "
        f"that fail verification)")


def _branches(spec: DatasetSpec, store: DatasetStore, branches_ok: bool, progress: bool,
              need_local: bool) -> list[Branch]:
    """The nominal branches: read when their files verify, else discovered and written."""
    if branches_ok:
        branches, info = _read_branches(store)
    else:
        branches, info = nominal_branches(spec, progress=progress, cache=store.root.parent / DISCOVERY_CACHE)
        if not branches:
            raise DatasetError(f"{spec.net.name}: discovery found no ACOPF solution at nominal load in "
                               f"{info.get('starts')} starts; cannot label a dataset")
        _write_branches(store, branches, info)
    if need_local and len(branches) < 2:
        raise DatasetError(
            f"{spec.net.name}: the network has a single optimum at nominal load ({branches[0].objective:.2f} $/h; "
            f"discovery tried {info.get('starts')} starts, {info.get('converged')} converged), so local_frac > 0 "
            f"cannot be served: run with local_frac=0, or widen the search (data.discovery.max_rounds, "
            f"data.discovery.n_box, ...; "
            f"`python -m acopfbench.discover {spec.net.source or spec.net.name}` shows what it finds)")
    return branches


def _read_dataset(spec: DatasetSpec, store: DatasetStore, n_shards: int, vkeys: dict[str, str], repair: str,
                  branches: list[Branch]) -> LabelledDataset:
    """The verified dataset's first ``spec.n_samples`` samples, with its meta and branches."""
    try:
        samples, sols = store.read(range(n_shards), vkeys)
        meta = store.read_meta()
    except CacheIntegrityError as exc:  # changed under the lock: only by a process that ignores it
        raise CacheIntegrityError(f"{exc}; repair with `{repair}`") from None
    samples = samples[samples["sample"] < spec.n_samples].reset_index(drop=True)
    sols = sols[sols["sample"] < spec.n_samples].reset_index(drop=True)
    meta["key"] = spec.key()
    meta["n_samples"] = spec.n_samples
    meta["variants"] = {v: spec.variant_content(v) | {"key": vk} for v, vk in vkeys.items()}
    return LabelledDataset(samples=samples, solutions=sols, meta=meta, branches=branches, path=str(store.root))


def _topology_meta(spec: DatasetSpec) -> dict:
    """The meta's ``topology`` entry where the samples' topology varies (nothing for ``fixed``): its
    name, its sentence for the card, the columns that say each sample's outage and what the
    certificate is computed on."""
    t = spec.sample_topology
    if not t.varies:
        return {}
    return {"topology": {"name": t.name, "sentence": t.sentence(),
                         "columns": {"br_out": "internal index of the branch out of service, -1: none",
                                     "gen_out": "internal index of the generator out of service, -1: none"},
                         "certificate": "the relaxation of each sample's own network (its element out)"}}


def _build_locked(spec: DatasetSpec, store: DatasetStore, writable: bool, repair: str, n_jobs: int, backend: str,
                  scheduler_address: str | None, progress: bool, need_local: bool) -> LabelledDataset:
    """Verify, rebuild what fails (discovery, labelling) and read the dataset, under the folder's lock."""
    root = store.root
    n_shards = -(-spec.n_samples // spec.shard_size)
    vkeys = {v: spec.variant_key(v) for v in spec.lagrangian_variants}
    state = _cache_state(spec, store, n_shards, vkeys)
    if not writable and (state.failed or not state.meta_ok or not state.branches_ok or state.todo):
        _refuse_read_only(store, state, vkeys, repair)
    for path, why in state.failed:
        log.warning("%s fails verification (%s): not used, rebuilding it", path, why)
    if not state.meta_ok:
        from acopfbench.core.versions import dataset_software
        from acopfbench.data.samplers import profile_csv
        series = profile_csv(spec.load_sampler)  # a profile's values (its digest is in the key), for the export
        store.write_json("meta.json", {"content": spec.content(), "created": time.strftime("%Y-%m-%dT%H:%M:%S"),
                                       "software": dataset_software(),  # not in the key: provenance only
                                       **({"load_profile_csv": series.decode()} if series else {}),
                                       **_topology_meta(spec)})
    branches = _branches(spec, store, state.branches_ok, progress, need_local)
    log.info("dataset %s: %d of %d shards cached at %s", spec.net.name, n_shards - len(state.todo), n_shards, root)
    if state.todo:
        label_shards(spec, branches, state.todo, root, n_jobs, backend, scheduler_address, progress)
    return _read_dataset(spec, store, n_shards, vkeys, repair, branches)
