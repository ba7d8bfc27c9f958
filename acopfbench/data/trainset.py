"""Training and test sets of a labelled dataset with an exact share of strictly local labels.

(:func:`training_set`.)  The samples without a global
label are skipped (counted in ``info``; ``keep_infeasible`` hands the infeasible and failed ones to
the method apart, for infeasibility-detection work); the test split is always labelled global.
:func:`out_of_distribution` replaces the test split by the globally labelled samples of another
dataset (``data.test_sampler``: the same network and labelling, another load sampler).
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from acopfbench.core.errors import ConfigError, DatasetError
from acopfbench.data.checks import LOCAL_SHORTFALL, _sizes, check_local_frac, check_test_frac, min_samples

log = logging.getLogger(__name__)

if TYPE_CHECKING:
    from acopfbench.data.dataset import LabelledDataset


@dataclass
class TrainingSet:
    """Training and test split of a labelled dataset with a given share of strictly local labels.

    ``train`` / ``test`` hold one row per sample with the chosen label's solution columns and
    ``label`` ("global" or "local") and ``label_branch``; the test split is labelled with the
    global solution and carries ``f_global``.
    """

    train: pd.DataFrame
    test: pd.DataFrame
    local_frac: float
    n_local: int
    info: dict
    #: ``keep_infeasible``: the samples without a label (``status`` ``infeasible`` or ``failed``),
    #: columns ``sample``, ``status``, ``pd``, ``qd``, split apart from the labelled ones
    #: (:func:`unlabelled_split`); empty otherwise.  Never evaluated by the harness.
    unlabelled_train: pd.DataFrame | None = None
    unlabelled_test: pd.DataFrame | None = None




def check_split(n: int, test_frac: float, case: str = "?", dropped: int = 0) -> tuple[int, int]:
    """(n_train, n_test) of ``n`` samples with a global label at ``test_frac``; :class:`ConfigError`
    for a test_frac outside (0, 1), :class:`DatasetError` when either set would be empty (with the
    minimum ``data.n_samples``).  Callers may run it before building a dataset."""
    test_frac = check_test_frac(test_frac)
    n_train, n_test = _sizes(n, test_frac)
    if min(n_train, n_test) < 1:
        need = min_samples(test_frac)
        why = (f" ({dropped} of the dataset's {n + dropped} samples have no global label and are not used)"
               if dropped else "")
        raise DatasetError(
            f"{case}: {n} samples with a global label{why} split at data.test_frac={test_frac} leave {n_train} "
            f"training and {n_test} test samples; both sets need at least one: use data.n_samples >= "
            f"{need + dropped} (at least {need} samples with a global label) or another data.test_frac")
    return n_train, n_test


def _fit_local_share(train_ids: np.ndarray, has_local: np.ndarray, local_frac: float, rng, case: str):
    """(training ids, number of local labels) with exactly ``round(local_frac * n)`` local labels.

    Where the split's samples with a strictly local solution are too few for that share (a local
    optimum that vanishes on part of the load range, as on WB2), the share is kept exact on a
    smaller training set: samples without a local solution (which could only carry the global
    label) are left out, chosen with the seed, until the share fits.  No local solution at all is a
    :class:`DatasetError`."""
    n = len(train_ids)
    n_cand = int(has_local.sum())
    if int(round(local_frac * n)) <= n_cand:
        return train_ids, int(round(local_frac * n))
    if n_cand == 0:
        raise DatasetError(
            f"{case}: local_frac={local_frac} needs training samples with a strictly local solution, but none "
            f"of the {n} training samples has one (see the dataset summary for failed or vanished branches)")
    m = n
    while int(round(local_frac * m)) > n_cand:
        m -= 1
    global_only = np.flatnonzero(~has_local)
    drop = set(rng.choice(global_only, size=n - m, replace=False).tolist())
    keep = np.array([i not in drop for i in range(n)])
    return train_ids[keep], int(round(local_frac * m))


def draw_split(samples: pd.DataFrame, seed: int, test_frac: float, case: str = "?"):
    """The split every training set of a dataset shares: ``(test_ids, train_ids, dropped, rng)``.

    The samples with a global label (``global_branch >= 0``, in table order) are permuted by
    ``numpy.random.default_rng(seed)``; the first ``round(test_frac * n)`` of the permutation are
    the test samples, the rest the training samples, both in permutation order.  ``dropped``
    counts the samples without a global label; ``rng`` is the generator after the permutation
    (:func:`training_set` draws its local labels from it)."""
    rng = np.random.default_rng(seed)
    smp = samples[samples.global_branch >= 0].reset_index(drop=True)
    dropped = int(len(samples) - len(smp))
    _, n_test = check_split(len(smp), test_frac, case, dropped)
    perm = rng.permutation(len(smp))
    ids = smp["sample"].to_numpy()
    return ids[perm[:n_test]], ids[perm[n_test:]], dropped, rng


def validation_split(n: int, val_frac: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(validation positions, training positions) among ``n`` training rows: the first
    ``max(1, round(val_frac * n))`` of ``numpy.random.default_rng(seed).permutation(n)`` (none
    for ``n <= 10``), the rows :meth:`acopfbench.learning.models.MLPRegressor.fit` holds out for
    early stopping."""
    perm = np.random.default_rng(seed).permutation(n)
    n_val = max(1, int(round(val_frac * n))) if n > 10 else 0
    return perm[:n_val], perm[n_val:]


def unlabelled(samples: pd.DataFrame) -> pd.DataFrame:
    """The samples without a global label whose ``status`` says why (``infeasible``, ``failed``), in
    table order: columns ``sample``, ``status``, ``pd``, ``qd`` and the outage's where the table has
    them (none in a table without ``status``)."""
    cols = ["sample", "status", "pd", "qd", *(c for c in OUTAGE_COLUMNS if c in samples)]
    if "status" not in samples:
        return pd.DataFrame(columns=cols)
    return samples[samples.status.isin(["infeasible", "failed"])][cols].reset_index(drop=True)


def unlabelled_split(samples: pd.DataFrame, seed: int, test_frac: float) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(train, test) of the samples without a global label whose ``status`` says why
    (:func:`unlabelled`): permuted by ``numpy.random.default_rng([seed, 1])`` (a stream of
    its own, so the labelled split does not move), the first ``round(test_frac * n)`` test."""
    un = unlabelled(samples)
    perm = np.random.default_rng([seed, 1]).permutation(len(un))
    n_test = int(round(test_frac * len(un)))
    return (un.iloc[perm[n_test:]].reset_index(drop=True), un.iloc[perm[:n_test]].reset_index(drop=True))


def training_set(ds: LabelledDataset, local_frac: float, seed: int = 0, test_frac: float = 0.1,
                 local_choice: str = "worst", local_shortfall: str = "shrink",
                 keep_infeasible: bool = False) -> TrainingSet:
    """``round(local_frac * N_train)`` training samples carry a strictly local label (chosen
    with ``seed`` among the samples that have one), the rest the global one; the test split
    (``test_frac``) always carries the global label.  ``local_choice``: "worst" (the highest-cost
    local solution, as the paper does for the 118-bus network) or "random".  ``local_shortfall``
    (:data:`LOCAL_SHORTFALL`): what happens when fewer training samples have a local solution
    than the share asks.  ``keep_infeasible``: the unlabelled samples in ``unlabelled_train`` /
    ``unlabelled_test``."""
    case = ds.meta.get("content", {}).get("case", "?")
    check_local_frac(local_frac)
    if local_choice not in ("worst", "random"):
        raise ConfigError(f"data.local_choice: local_choice must be 'worst' or 'random', got {local_choice!r}")
    if local_shortfall not in LOCAL_SHORTFALL:
        raise ConfigError(f"data.local_shortfall={local_shortfall!r}: expected one of {', '.join(LOCAL_SHORTFALL)}")
    ds.require_global()
    test_ids, train_ids, dropped, rng = draw_split(ds.samples, seed, test_frac, case)
    n_test = len(test_ids)
    sol = ds.solutions
    ok = sol[sol.status == "ok"]
    glob = ok[ok.label == "global"].set_index("sample")
    loc = ok[ok.label == "local"]
    if local_choice == "worst":
        loc = loc.sort_values(["sample", "objective"]).groupby("sample").tail(1).set_index("sample")
    else:
        loc = loc.groupby("sample").sample(n=1, random_state=seed).set_index("sample")
    has_local = np.isin(train_ids, loc.index.to_numpy())
    n_split = len(train_ids)
    candidates = train_ids[has_local]
    if local_shortfall == "shrink":
        train_ids, n_local = _fit_local_share(train_ids, has_local, local_frac, rng, case)
    else:
        n_local = min(int(round(local_frac * n_split)), len(candidates))
        if local_frac > 0 and len(candidates) == 0:
            _fit_local_share(train_ids, has_local, local_frac, rng, case)  # the same DatasetError
    n_train = len(train_ids)
    if n_train < n_split:
        log.warning("%s: only %d of %d training samples have a strictly local solution; local_frac=%s is kept "
                    "exact on %d training samples (%d samples without a local solution left out)",
                    case, len(candidates), n_split, local_frac, n_train, n_split - n_train)
    elif n_local < int(round(local_frac * n_split)):
        log.warning("%s: only %d of %d training samples have a strictly local solution; local_frac=%s asked for "
                    "%d, so every one of them is labelled local: local_frac achieved %.4f "
                    "(data.local_shortfall=keep; shrink keeps the share exact on a smaller training set)",
                    case, len(candidates), n_split, local_frac, int(round(local_frac * n_split)), n_local / n_split)
    local_ids = set(rng.choice(candidates, size=n_local, replace=False).tolist()) if n_local else set()
    rows = []
    for sid in train_ids:
        src = loc.loc[sid] if sid in local_ids else glob.loc[sid]
        r = src.to_dict()
        r["sample"] = int(sid)
        r["label_branch"] = int(src["branch"])
        rows.append(r)
    train = pd.DataFrame(rows)
    s_idx = ds.samples.set_index("sample")
    _add_loads(train, s_idx)
    test = global_rows(ds, test_ids, glob, s_idx)
    info = {"n_train": n_train, "n_test": int(n_test), "n_local": n_local, "local_frac": local_frac,
            "n_train_split": n_split, "train_left_out_without_local": n_split - n_train,
            "samples_without_global": dropped, "train_with_local_available": int(has_local.sum()),
            "local_choice": local_choice, "seed": seed, "local_shortfall": local_shortfall,
            "local_frac_achieved": n_local / n_train if n_train else float("nan")}
    un_train = un_test = None
    if keep_infeasible:
        un_train, un_test = unlabelled_split(ds.samples, seed, test_frac)
        info.update({"n_unlabelled_train": len(un_train), "n_unlabelled_test": len(un_test)})
    return TrainingSet(train=train, test=test, local_frac=local_frac, n_local=n_local, info=info,
                       unlabelled_train=un_train, unlabelled_test=un_test)


#: The samples' outage columns (a dataset whose topology varies: :mod:`acopfbench.data.topology`),
#: carried into every training and test row.
OUTAGE_COLUMNS = ("br_out", "gen_out")


def _add_loads(df: pd.DataFrame, s_idx: pd.DataFrame) -> None:
    """Each row's load (``pd``, ``qd``), ``f_global`` and, where the samples table has them, its
    outage (``br_out``, ``gen_out``), from the samples table indexed by sample."""
    df["pd"] = [s_idx.at[s, "pd"] for s in df["sample"]]
    df["qd"] = [s_idx.at[s, "qd"] for s in df["sample"]]
    df["f_global"] = [s_idx.at[s, "f_global"] for s in df["sample"]]
    for c in OUTAGE_COLUMNS:
        if c in s_idx.columns:
            df[c] = [int(s_idx.at[s, c]) for s in df["sample"]]


def global_rows(ds: LabelledDataset, ids, glob: pd.DataFrame | None = None,
                s_idx: pd.DataFrame | None = None) -> pd.DataFrame:
    """The test rows of the samples ``ids`` of ``ds`` (each with a global label), in that order: the
    global solution's row (``label_branch`` its branch), the load (``pd``, ``qd``), ``f_global`` and
    ``n_optima`` (the distinct optima the labelling found: the regime the load is in).  ``glob``,
    ``s_idx``: the global rows by sample and the samples table by sample, where the caller has them."""
    if glob is None:
        sol = ds.solutions
        glob = sol[(sol.status == "ok") & (sol.label == "global")].set_index("sample")
    s_idx = ds.samples.set_index("sample") if s_idx is None else s_idx
    test = glob.loc[np.asarray(ids, dtype=int)].reset_index()
    test["label_branch"] = test["branch"]
    _add_loads(test, s_idx)
    test["n_optima"] = [int(s_idx.at[s, "n_ok"]) for s in test["sample"]]  # distinct optima found (a label)
    return test


def out_of_distribution(ts: TrainingSet, test_ds: LabelledDataset, keep_infeasible: bool = False) -> TrainingSet:
    """``ts`` with its test split replaced by the test loads' own dataset ``test_ds`` (another load
    sampler, ``data.test_sampler``): every sample of it with a global label, in sample order
    (:func:`global_rows`); those without one are left out, as in any test split, and counted
    (``info["test_samples_without_global"]``, of ``info["test_dataset_samples"]``).  The training
    split and its info are unchanged; ``info["n_test"]`` is the new split's size,
    ``info["n_test_in_distribution"]`` the size of the split it replaces (not evaluated).
    ``keep_infeasible``: ``unlabelled_test`` holds ``test_ds``'s unlabelled samples (:func:`unlabelled`)."""
    test_ds.require_global()
    smp = test_ds.samples
    ids = smp.loc[smp.global_branch >= 0, "sample"].to_numpy()
    test = global_rows(test_ds, ids)
    info = {**ts.info, "n_test": len(test), "n_test_in_distribution": ts.info["n_test"],
            "test_dataset_samples": int(len(smp)), "test_samples_without_global": int(len(smp) - len(ids))}
    un_test = ts.unlabelled_test
    if keep_infeasible:
        un_test = unlabelled(smp)
        info["n_unlabelled_test"] = len(un_test)
    return dataclasses.replace(ts, test=test, info=info, unlabelled_test=un_test)
