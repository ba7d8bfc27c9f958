"""Labelled multi-solution datasets: every local optimum per sampled load, certified global labels.

Pipeline for one network (:func:`build_dataset`):

1. **Branches at nominal load**: :func:`acopfbench.discovery.discover` finds the distinct local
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
   multipliers is stored for each configured Lagrangian variant (the second network's target).
4. **Certificate**: the SOC relaxation's lower bound per sample, ``gap = (f_global - f_lower) /
   f_global``; the global label is ``certified`` when ``gap <= 1e-4``.
5. **Storage** (:class:`acopfbench.store.DatasetStore`): Parquet shards of ``shard_size``
   consecutive samples under ``<cache>/<case>-<key>/``, each written to its writer's temporary name
   and renamed (atomic), with Parquet page checksums and its SHA-256 recorded in ``manifest.json``;
   every file is verified before it is used, and one that fails (altered, truncated, unknown to
   the manifest) is reported and rebuilt, or, in a read-only cache, refused with
   :class:`~acopfbench.errors.CacheIntegrityError`.  A build holds the folder's lock, so two builds
   of one dataset run one after the other and a rerun resumes at the first missing shard.  The key
   hashes everything that changes the content (network, sampler, solver options, relaxation,
   discovery settings, schema and package version); the dataset size is not part of it, so a
   larger dataset reuses the shards of a smaller one.
6. **Parallel**: shards are labelled by one process per core through joblib (one IPOPT each,
   ``OMP_NUM_THREADS=1``), or on a Dask cluster through joblib's dask backend
   (``backend="dask"``, ``scheduler_address``).
"""

from __future__ import annotations

import hashlib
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

from . import __version__
from .acopf import (ACOPF, DEFAULT_IPOPT_OPTIONS, WARM_START_OPTIONS, SolveResult, primal_start,
                    warm_start)
from .discovery import OBJ_RTOL, discover, same_point
from .errors import CacheIntegrityError, ConfigError, DatasetError
from .network import Network
from .store import DatasetStore

log = logging.getLogger(__name__)

#: 2: page checksums and manifest.json (files of schema 1 carry neither and are not reused)
SCHEMA_VERSION = 2
from .tolerances import CERTIFIED_GAP  # noqa: E402  (re-exported)

#: Per-case defaults of the paper: +-1 % for the 22-bus, +-0.5 % for the 118-bus network.
DEFAULT_VARIATION = {"case22loop": 0.01, "case118mod": 0.005, "case39": 0.01}


@dataclass
class DatasetSpec:
    """Everything that defines a dataset's content (its hash is the cache key), plus its size."""

    net: Network = field(repr=False)
    n_samples: int = 4000
    variation: float = 0.01
    seed: int = 0
    lagrangian_variants: tuple[str, ...] = ("faithful",)
    certificate: bool = True
    discovery: dict = field(default_factory=lambda: {"seed": 0, "n_gaussian": 20, "n_uniform": 20,
                                                     "windings": [1], "n_pairs": 0})
    acopf_options: dict = field(default_factory=lambda: dict(DEFAULT_IPOPT_OPTIONS))
    warm_options: dict = field(default_factory=lambda: dict(WARM_START_OPTIONS))
    shard_size: int = 100

    def __post_init__(self):
        for key, value in (("data.n_samples", self.n_samples), ("data.shard_size", self.shard_size)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ConfigError(f"{key}={value!r}: must be an integer >= 1 (the number of load samples"
                                  f"{' per Parquet shard' if key == 'data.shard_size' else ''})")
        if not 0 <= self.variation < 1:
            raise ConfigError(f"data.variation={self.variation!r}: the per-bus load factor is U(1 - v, 1 + v), "
                              f"so v must be in [0, 1)")

    def content(self) -> dict:
        """The content-defining settings (JSON-serialisable)."""
        return {
            "schema": SCHEMA_VERSION,
            "package_version": __version__,
            "network": self.net.fingerprint(),
            "case": self.net.name,
            "sampler": {"kind": "uniform_per_bus", "variation": self.variation, "seed": self.seed},
            "acopf_options": self.acopf_options,
            "warm_options": self.warm_options,
            "certificate": self.certificate,
            "relaxation": _relaxation_settings() if self.certificate else None,
            "discovery": self.discovery,
            "shard_size": self.shard_size,
        }

    def key(self) -> str:
        """Cache key of the labels (ACOPF branches and certificates); Lagrangian targets have their own."""
        return hashlib.sha256(json.dumps(self.content(), sort_keys=True, default=str).encode()).hexdigest()[:16]

    def variant_content(self, variant: str) -> dict:
        from .lagrangian import LAGRANGIAN_IPOPT_OPTIONS, VARIANTS
        if variant not in VARIANTS:
            raise ValueError(f"unknown Lagrangian variant {variant!r}; valid: {', '.join(VARIANTS)}")
        return {"labels": self.key(), "variant": variant, "settings": _jsonable(VARIANTS[variant]),
                "ipopt": LAGRANGIAN_IPOPT_OPTIONS}

    def variant_key(self, variant: str) -> str:
        """Cache key of one variant's Lagrangian targets (covers the labels' key)."""
        return hashlib.sha256(json.dumps(self.variant_content(variant), sort_keys=True,
                                         default=str).encode()).hexdigest()[:12]


def _relaxation_settings() -> dict:
    from . import relaxation
    return {"kind": "soc_jabr", "ipopt": relaxation.DEFAULT_IPOPT_OPTIONS,
            "version": getattr(relaxation, "RELAXATION_VERSION", 1)}


def _jsonable(obj):
    return json.loads(json.dumps(obj, default=lambda o: list(o) if isinstance(o, tuple) else str(o)))


# ------------------------------------------------------------------------------------------------
# sampling
# ------------------------------------------------------------------------------------------------

def sample_loads(net: Network, indices, variation: float, seed: int):
    """Loads (pd, qd), each (len(indices), n_bus) p.u., of the given sample indices."""
    indices = np.atleast_1d(np.asarray(indices, dtype=int))
    if not (0 <= variation < 1):
        raise ValueError(f"load variation must be in [0, 1), got {variation}")
    f = np.empty((len(indices), net.n_bus))
    for r, k in enumerate(indices):
        f[r] = np.random.default_rng([int(seed), int(k)]).uniform(1 - variation, 1 + variation, net.n_bus)
    return net.pd * f, net.qd * f


# ------------------------------------------------------------------------------------------------
# labelling (runs in worker processes)
# ------------------------------------------------------------------------------------------------

@dataclass
class Branch:
    """A solution branch at nominal load (the start of its continuation)."""

    index: int
    objective: float
    found_by: str
    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray


_CONTEXT: dict = {}


def _acopf(spec: DatasetSpec) -> ACOPF:
    """The ACOPF of the spec's network, solving with ``spec.acopf_options`` unless a call overrides them."""
    return ACOPF(spec.net, options=spec.acopf_options)


def _context(spec: DatasetSpec):
    """Per-process models, built once per dataset key and reused for every shard."""
    key = spec.key()
    ctx = _CONTEXT.get(key)
    if ctx is None:
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        ctx = {"acopf": _acopf(spec), "lag": {}}
        if spec.certificate:
            from .relaxation import SOCRelaxation
            ctx["soc"] = SOCRelaxation(spec.net)
        _CONTEXT.clear()
        _CONTEXT[key] = ctx
    return ctx


def _track(nlp: ACOPF, branch: Branch, pd, qd, spec: DatasetSpec) -> tuple[SolveResult, str]:
    """Continue ``branch`` to the load (pd, qd): primal-dual warm start from its nominal optimum,
    then a primal start at its nominal voltages."""
    res = nlp.solve(pd, qd, start=warm_start(None, spec.warm_options, kind="continuation",
                                             x=branch.x, lam_x=branch.lam_x, lam_g=branch.lam_g))
    if res.success:
        return res, "warm"
    va, vm, _, _ = nlp.unpack(branch.x)
    res = nlp.solve(pd, qd, start=primal_start(nlp, vm, va, pd=pd, qd=qd, kind="continuation_primal"))
    return res, "primal"


def _nearest_nominal(objective: float, branches: list[Branch]) -> set[int]:
    """Positions of the nominal branches whose objective is nearest to ``objective`` (ties within
    the discovery's tolerance all count)."""
    d = np.array([abs(objective - br.objective) for br in branches])
    return {j for j in range(len(branches)) if d[j] <= d.min() + OBJ_RTOL * max(1.0, abs(objective))}


def landed_on(b: int, tries: list[tuple[SolveResult, str]], branches: list[Branch]) -> int | None:
    """The label guard: the branch ``j != b`` whose KKT point the retry of branch ``b`` (any
    attempt but the primal-dual continuation ``"warm"``: the primal start at its nominal voltages,
    the flat start of the nominal global branch) reached instead of its own, or None.

    The solution belongs to branch ``j`` when its objective is nearer to branch ``j``'s nominal
    objective than to ``b``'s, or when it is the same point (objective and voltages,
    :func:`~acopfbench.discovery.same_point`) as branch ``j``'s own continuation at this sample;
    that continuation counts only when it succeeded and its objective is nearest to ``j``'s."""
    res = tries[b][0]
    near = _nearest_nominal(res.objective, branches)
    if b not in near:
        return min(near)
    for j, (other, o_attempt) in enumerate(tries):
        if (j != b and o_attempt == "warm" and other.success and j in _nearest_nominal(other.objective, branches)
                and same_point(res, other)):
            return j
    return None


def label_samples(spec: DatasetSpec, branches: list[Branch], indices) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Label the samples ``indices``: (samples table, solutions table), see :func:`build_dataset`.

    Branch statuses: ``ok``; ``failed`` (IPOPT's status in ``ipopt_status``); ``merged_with_<j>``
    (the same point as the cheaper branch ``j``: the branch vanished); ``landed_on_branch_<j>``
    (a retry reached branch ``j``'s point, see :func:`landed_on`)."""
    ctx = _context(spec)
    nlp: ACOPF = ctx["acopf"]
    pds, qds = sample_loads(spec.net, indices, spec.variation, spec.seed)
    sample_rows, sol_rows = [], []
    for k, pd_, qd_ in zip(np.atleast_1d(indices), pds, qds):
        tries: list[tuple[SolveResult, str]] = []
        for br in branches:
            res, attempt = _track(nlp, br, pd_, qd_, spec)
            if br.index == 0 and not res.success:
                res, attempt = nlp.solve(pd_, qd_, start="flat"), "flat"
            tries.append((res, attempt))
        results: list[tuple[SolveResult, str, str]] = []
        for b, (res, attempt) in enumerate(tries):
            status = "ok" if res.success else "failed"
            if res.success:
                j = landed_on(b, tries, branches) if attempt != "warm" else None
                if j is not None:
                    status = f"landed_on_branch_{j}"
                else:
                    for j, (other, _, ost) in enumerate(results):
                        if ost == "ok" and same_point(res, other):
                            status = f"merged_with_{j}"
                            break
            results.append((res, attempt, status))
        ok = [(b, r) for b, (r, _, st) in enumerate(results) if st == "ok"]
        have_global = bool(ok) and results[0][2] == "ok"
        g_branch = min(ok, key=lambda t: t[1].objective)[0] if have_global else -1
        f_global = results[g_branch][0].objective if have_global else np.nan
        srow = {"sample": int(k), "pd": pd_, "qd": qd_, "n_ok": len(ok), "global_branch": g_branch,
                "f_global": f_global}
        if spec.certificate:
            rel = ctx["soc"].solve(pd_, qd_)
            lb = rel.lower_bound if rel.success else np.nan
            gap = (f_global - lb) / f_global if have_global and rel.success else np.nan
            srow.update(lower_bound=lb, soc_status=rel.status, gap=gap,
                        certified=bool(np.isfinite(gap) and gap <= CERTIFIED_GAP), soc_time_s=rel.solve_time_s)
        sample_rows.append(srow)
        for b, (res, attempt, status) in enumerate(results):
            row = {
                "sample": int(k), "branch": b, "status": status, "ipopt_status": res.status,
                "success": bool(res.success), "attempt": attempt,
                "label": ("global" if b == g_branch else "local") if status == "ok" and have_global else "none",
                "objective": res.objective, "iterations": res.iterations, "solve_time_s": res.solve_time_s,
                "max_violation": res.max_violation,
                "vm": res.vm, "va": res.va, "pg": res.pg, "qg": res.qg, "lam_p": res.lam_p, "lam_q": res.lam_q,
            }
            sol_rows.append(row)
    return _frame(sample_rows), _frame(sol_rows)


def lagrangian_targets(spec: DatasetSpec, solutions: pd.DataFrame, samples: pd.DataFrame, variant: str) -> pd.DataFrame:
    """The partial-Lagrangian minimiser (variant ``variant``) at each successful solution's own
    multipliers: one row per (sample, branch) of ``solutions``, columns ``lag_<variant>_*``; a row
    whose solution failed is kept with status ``not_solved`` and NaN arrays."""
    from .lagrangian import make_lagrangian
    ctx = _context(spec)
    if variant not in ctx["lag"]:
        ctx["lag"][variant] = make_lagrangian(spec.net, variant)
    lag = ctx["lag"][variant]
    loads = samples.set_index("sample")
    v = variant
    rows = []
    for r in solutions.itertuples():
        row = {"sample": int(r.sample), "branch": int(r.branch)}
        if r.status == "ok":
            lr = lag.solve(r.lam_p, r.lam_q, loads.at[r.sample, "pd"], loads.at[r.sample, "qd"])
            row.update({f"lag_{v}_status": lr.status, f"lag_{v}_success": bool(lr.success),
                        f"lag_{v}_iterations": lr.iterations, f"lag_{v}_time_s": lr.solve_time_s,
                        f"lag_{v}_vm": lr.vm, f"lag_{v}_va": lr.va, f"lag_{v}_pg": lr.pg, f"lag_{v}_qg": lr.qg})
        else:
            nanv, nang = np.full(spec.net.n_bus, np.nan), np.full(spec.net.n_gen, np.nan)
            row.update({f"lag_{v}_status": "not_solved", f"lag_{v}_success": False, f"lag_{v}_iterations": -1,
                        f"lag_{v}_time_s": np.nan, f"lag_{v}_vm": nanv, f"lag_{v}_va": nanv,
                        f"lag_{v}_pg": nang, f"lag_{v}_qg": nang})
        rows.append(row)
    return _frame(rows)


def _frame(rows: list[dict]) -> pd.DataFrame:
    df = pd.DataFrame(rows)
    for c in df.columns:
        if len(df) and isinstance(df[c].iloc[0], np.ndarray):
            df[c] = [np.asarray(v, dtype=float) for v in df[c]]
    return df


def _process_shard(spec: DatasetSpec, branches: list[Branch], shard: int, store_dir: str):
    """Worker entry: label one shard (unless its label files verify) and add its Lagrangian-target
    files that do not verify, each written atomically and recorded in the manifest; returns
    (shard, n_samples, seconds)."""
    t0 = time.perf_counter()
    store = DatasetStore(Path(store_dir))
    lo = shard * spec.shard_size
    idx = np.arange(lo, lo + spec.shard_size)
    if store.has_shard(shard):
        samples, sols = store.read([shard])
    else:
        samples, sols = label_samples(spec, branches, idx)
        store.write_shard(shard, samples, sols)
    for v in spec.lagrangian_variants:
        vkey = spec.variant_key(v)
        if not store.has_variant(shard, v, vkey):
            store.write_frame(lagrangian_targets(spec, sols, samples, v), store.variant_path(shard, v, vkey),
                              {"variant": spec.variant_content(v)})
    return shard, len(idx), time.perf_counter() - t0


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
            out["soc_failed"] = int(self.samples.lower_bound.isna().sum())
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
            f"{f'; the load variation data.variation={var} may be too wide for this network' if var else ''}"
            f" (dataset {self.path or '?'})")


def default_cache_dir() -> Path:
    return Path(os.environ.get("ACOPFBENCH_CACHE", Path.cwd() / "runs" / "datasets"))


def nominal_branches(spec: DatasetSpec, progress: bool = False) -> tuple[list[Branch], dict]:
    d = dict(spec.discovery)
    d["windings"] = tuple(d.get("windings", (1,)))
    res = discover(spec.net, seed=d.get("seed", 0), n_gaussian=d.get("n_gaussian", 20),
                   n_uniform=d.get("n_uniform", 20), windings=d["windings"], n_pairs=d.get("n_pairs", 0),
                   nlp=_acopf(spec), progress=progress)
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
    from .cases import valid_names
    default = DatasetSpec(spec.net)
    parts = [f"case={spec.net.name if spec.net.name in valid_names() else spec.net.source}",
             f"data.n_samples={spec.n_samples}", f"data.variation={spec.variation}"]
    if spec.seed != default.seed:
        parts.append(f"data.seed={spec.seed}")
    if spec.shard_size != default.shard_size:
        parts.append(f"data.shard_size={spec.shard_size}")
    if not spec.certificate:
        parts.append("data.certificate=false")
    if tuple(spec.lagrangian_variants) != default.lagrangian_variants:
        parts.append(f"data.lagrangian_variants=[{','.join(spec.lagrangian_variants)}]")
    for k, v in spec.discovery.items():
        if default.discovery.get(k) != v:
            parts.append(f"data.discovery.{k}={json.dumps(v).replace(' ', '')}")
    return "python -m acopfbench.build_data " + " ".join(parts) + f" data.cache_dir={cache_dir}"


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
        raise CacheIntegrityError(f"{root}: the dataset folder is absent and cannot be created ({exc.strerror}); "
                                  f"build it where the cache is writable: `{repair}`") from None
    store = DatasetStore(root)
    writable = store.writable()
    with store.locked(exclusive=writable):
        if writable:
            store.remove_stale_tmp()
        ds = _build_locked(spec, store, writable, repair, n_jobs, backend, scheduler_address, progress, need_local)
    ds.build_time_s = time.perf_counter() - t0
    ds.require_global()
    return ds


def _build_locked(spec: DatasetSpec, store: DatasetStore, writable: bool, repair: str, n_jobs: int, backend: str,
                  scheduler_address: str | None, progress: bool, need_local: bool) -> LabelledDataset:
    root = store.root
    n_shards = -(-spec.n_samples // spec.shard_size)
    vkeys = {v: spec.variant_key(v) for v in spec.lagrangian_variants}
    failed: list[tuple[Path, str]] = []  # present but failing verification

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
    if not writable and (failed or not meta_ok or not branches_ok or todo):
        missing = [p for p in [root / "meta.json", root / "branches.npz", root / "branches.json"]
                   + [p for k in todo for p in store.shard_paths(k)]
                   + [store.variant_path(k, v, vk) for k in todo for v, vk in vkeys.items()]
                   if not p.exists()]
        bad = [f"{p}: {why}" for p, why in failed] + [f"{p}: missing" for p in missing]
        if store.manifest_problem():
            bad.insert(0, f"{root / 'manifest.json'}: {store.manifest_problem()}")
        more = f" (and {len(bad) - 3} more)" if len(bad) > 3 else ""
        raise CacheIntegrityError(
            f"{'; '.join(bad[:3])}{more}. The dataset folder {root} is not writable, so the file(s) cannot be "
            f"rebuilt here; repair with `{repair}` run by a user who can write there (it rebuilds only the files "
            f"that fail verification)")
    for path, why in failed:
        log.warning("%s fails verification (%s): not used, rebuilding it", path, why)

    if not meta_ok:
        store.write_json("meta.json", {"content": spec.content(), "created": time.strftime("%Y-%m-%dT%H:%M:%S")})
    if branches_ok:
        branches, info = _read_branches(store)
    else:
        branches, info = nominal_branches(spec, progress=progress)
        if not branches:
            raise DatasetError(f"{spec.net.name}: discovery found no ACOPF solution at nominal load in "
                               f"{info.get('starts')} starts; cannot label a dataset")
        _write_branches(store, branches, info)
    if need_local and len(branches) < 2:
        raise DatasetError(
            f"{spec.net.name}: the network has a single optimum at nominal load ({branches[0].objective:.2f} $/h; "
            f"discovery tried {info.get('starts')} starts, {info.get('converged')} converged), so local_frac > 0 "
            f"cannot be served: run with local_frac=0, or search more starts (data.discovery.*)")

    log.info("dataset %s: %d of %d shards cached at %s", spec.net.name, n_shards - len(todo), n_shards, root)
    if todo:
        _label_shards(spec, branches, todo, root, n_jobs, backend, scheduler_address, progress)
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
    return LabelledDataset(samples=samples, solutions=sols, meta=meta, branches=branches, path=str(root))


def _label_shards(spec, branches, todo, root, n_jobs, backend, scheduler_address, progress) -> None:
    from joblib import Parallel, delayed, parallel_config

    os.environ["OMP_NUM_THREADS"] = "1"
    from .progress import Progress

    bar = Progress(len(todo) * spec.shard_size, desc=f"label {spec.net.name}", unit="load", logger=log,
                   bar=progress)
    cfg = {"backend": backend, "n_jobs": n_jobs}
    client = None
    if backend == "dask":
        from dask.distributed import Client
        client = Client(scheduler_address) if scheduler_address else Client(processes=True)
        cfg = {"backend": "dask", "n_jobs": n_jobs}
    try:
        with parallel_config(**cfg):
            jobs = (delayed(_process_shard)(spec, branches, k, str(root)) for k in todo)
            for _, n, _ in Parallel(return_as="generator_unordered")(jobs):
                bar.update(n)
    finally:
        bar.close()
        if client is not None:
            client.close()


from .trainset import TrainingSet, check_split, training_set  # noqa: E402  (re-exported)

__all__ = ["Branch", "CERTIFIED_GAP", "DEFAULT_VARIATION", "DatasetSpec", "DatasetStore", "LabelledDataset",
           "TrainingSet", "build_dataset", "check_split", "label_samples", "lagrangian_targets", "landed_on",
           "nominal_branches", "repair_command", "sample_loads", "training_set"]
