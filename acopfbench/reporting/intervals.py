"""Results repeated over seeds: per sweep point, the mean over seeds and a 95 % bootstrap interval
over seeds and test loads, for :mod:`acopfbench.report` and :mod:`acopfbench.reporting.paper_figures`.

A run's ``seed`` drives its training split, the choice of its local labels, the networks'
initialisation and its random starts (``conf/config.yaml``); the dataset (``data.seed``) is the
same for every seed.  A point (case, method, local_frac) run with seeds s_1..s_k has one run each,
with its per-test-load results in the run's instances table (:func:`acopfbench.reporting.paper_figures.instances`).

* **Estimate**: the mean over the k seeds of the run's metric as logged (``metrics.json``), so one
  seed reports exactly the number of its run.
* **Interval** (:func:`interval`): a two-stage percentile bootstrap.  One replicate draws k seeds
  with replacement and, for each drawn seed, that run's test loads with replacement; it recomputes
  the metric on the drawn loads (:data:`STATS`, the definitions of :mod:`acopfbench.bench.metrics`) and
  averages over the drawn seeds.  The 2.5 % and 97.5 % quantiles of ``n_boot`` replicates bound
  the interval.  Each run's load resamples come from a pool of ``n_boot`` replicates, of which
  every drawn seed takes one at random.
* **One seed**: no interval (NaN, ``interval`` = "none (1 seed)"): a load-only bootstrap would
  leave out the spread between seeds, which is what the interval is for.
* A maximum over loads (``cost_ratio_max``, ``max_violation``) is bootstrapped over seeds only:
  a resample's maximum never exceeds the run's, so resampling loads would bias it low.
* A run whose instances cannot be read gets a seeds-only bootstrap (``interval`` says so).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd

from acopfbench.core import checks
from acopfbench.core.tolerances import GLOBAL_RTOL

#: the keys of a sweep point
POINT = ["case", "method", "local_frac"]


def check_report_settings(n_boot, level, boot_seed, key: str = "report") -> None:
    """Refuse bootstrap settings no interval can be computed with: ``level`` outside (0, 1) (a
    level of -0.5 or 1.5 gives reversed or empty bounds), ``n_boot`` < 1, ``boot_seed`` < 0
    (:class:`~acopfbench.core.errors.ConfigError` naming the key)."""
    checks.number(f"{key}.level", level, lo=0, hi=1, lo_open=True, hi_open=True)
    checks.integer(f"{key}.n_boot", n_boot, lo=1)
    checks.integer(f"{key}.boot_seed", boot_seed, lo=0)


@dataclass(frozen=True)
class Stat:
    """A metric as a reduction over test loads: ``reduce`` of ``value(df)`` over the loads where
    ``mask(df)`` holds (all loads without a mask).  ``reduce``: mean | max | median."""

    value: Callable[[pd.DataFrame], np.ndarray]
    reduce: str = "mean"
    mask: Callable[[pd.DataFrame], np.ndarray] | None = None


def _a(df, col, dtype=float):
    return df[col].to_numpy(dtype)


def _ratio(df):
    return _a(df, "objective") / _a(df, "f_global")


def _ok(df):
    return _a(df, "success", bool)


def _t(df):
    return _a(df, "time_s") + _a(df, "inference_time_s")


def _pf_ratio(df):
    return _a(df, "predicted_cost") / _a(df, "f_global")


def _global(df):
    """1 where the final solve converged at the global cost (within GLOBAL_RTOL), else 0."""
    return (_ok(df) & (_ratio(df) <= 1 + GLOBAL_RTOL)).astype(float)


def _pf_global(df):
    """1 where the predicted cost is within GLOBAL_RTOL of the global, else 0 (power_flow)."""
    return (np.abs(_pf_ratio(df) - 1) <= GLOBAL_RTOL).astype(float)


def _n_optima(df):
    """The distinct optima labelled for each test load (``n_optima``; -1: not known)."""
    return _a(df, "n_optima")


def _regime(global_value) -> dict[str, Stat]:
    """The statistics of the loads' regime (their ``n_optima``, written by
    :func:`acopfbench.bench.harness.evaluate`; a table of an older run lacks it, the statistic is then
    NaN): the share of the loads of known count with two or more optima, and the global rate over
    those loads only (NaN where there is none)."""
    return {"multi_optima_rate": Stat(lambda d: (_n_optima(d) >= 2).astype(float), "mean",
                                      lambda d: _n_optima(d) >= 0),
            "multi_optima_global_rate": Stat(global_value, "mean", lambda d: _n_optima(d) >= 2)}


#: Method kind -> metric -> its definition over test loads, as :mod:`acopfbench.bench.metrics` computes
#: it (``tests/test_intervals.py`` checks each against :func:`acopfbench.bench.metrics.compute`).
STATS: dict[str, dict[str, Stat]] = {
    "acopf": {
        "cost_ratio_mean": Stat(_ratio, "mean", _ok),
        "cost_ratio_max": Stat(_ratio, "max", _ok),
        "global_rate": Stat(_global),
        "convergence_rate": Stat(lambda d: _ok(d).astype(float)),
        **_regime(_global),
        "ipopt_iter_median": Stat(lambda d: _a(d, "iterations"), "median"),
        "ipopt_time_mean_s": Stat(lambda d: _a(d, "time_s")),
        "time_mean_s": Stat(_t),
        **{f"{b}_{k}": s for b in ("flat", "random") for k, s in {
            "global_rate": Stat(lambda d, b=b: (_a(d, f"{b}_success", bool)
                                                & (_a(d, f"{b}_objective") / _a(d, "f_global") <= 1 + GLOBAL_RTOL)
                                                ).astype(float)),
            "time_mean_s": Stat(lambda d, b=b: _a(d, f"{b}_time_s")),
        }.items()},
        **{f"speedup_vs_{b}_mean": Stat(lambda d, b=b: _a(d, f"{b}_time_s") / _t(d)) for b in ("flat", "random")},
        **{f"speedup_vs_{b}_median": Stat(lambda d, b=b: _a(d, f"{b}_time_s") / _t(d), "median")
           for b in ("flat", "random")},
        **{f"iter_ratio_vs_{b}_median": Stat(lambda d, b=b: _a(d, f"{b}_iterations")
                                             / np.maximum(_a(d, "iterations"), 1), "median")
           for b in ("flat", "random")},
    },
    "power_flow": {
        "cost_ratio_mean": Stat(_pf_ratio),
        "cost_ratio_max": Stat(_pf_ratio, "max"),
        "global_rate": Stat(_pf_global),
        "convergence_rate": Stat(lambda d: _a(d, "pf_converged", bool).astype(float)),
        **_regime(_pf_global),
        "pf_cost_ratio_mean": Stat(lambda d: _a(d, "pf_cost") / _a(d, "f_global"), "mean",
                                   lambda d: _a(d, "pf_converged", bool)),
        "max_violation": Stat(lambda d: _a(d, "max_violation"), "max"),
    },
}

#: the metrics the report's tables and claims quote with an interval
TABLE_METRICS = ["cost_ratio_mean", "cost_ratio_max", "global_rate", "convergence_rate", "speedup_vs_random_mean",
                 "iter_ratio_vs_flat_median", "pf_cost_ratio_mean", "max_violation", "speedup_vs_flat_median",
                 "iter_ratio_vs_random_median", "ipopt_iter_median", "flat_global_rate", "random_global_rate",
                 "time_mean_s", "flat_time_mean_s", "random_time_mean_s"]


def kind_of(df: pd.DataFrame) -> str:
    """The method kind of a per-instance table: power_flow (Baker's) where it has a power flow."""
    return "power_flow" if "pf_converged" in df else "acopf"


def reduce(values: np.ndarray, stat: Stat, mask: np.ndarray | None, idx: np.ndarray) -> np.ndarray:
    """``stat`` on the loads ``idx`` (shape (B, n): B resamples of n loads): B values; NaN where no
    load of a resample is in the mask, and where the value is not finite (as metrics.json)."""
    v = values[idx]
    m = np.ones_like(v, dtype=bool) if mask is None else mask[idx]
    cnt = m.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        if stat.reduce == "mean":
            out = np.where(m, v, 0.0).sum(axis=1) / cnt
        elif stat.reduce == "max":
            out = np.where(m, v, -np.inf).max(axis=1)
        elif stat.reduce == "median":
            out = np.nanmedian(np.where(m, v, np.nan), axis=1)
        else:
            raise ValueError(f"Stat.reduce must be mean, max or median, got {stat.reduce!r}")
    out = np.where(cnt > 0, out, np.nan)
    return np.where(np.isfinite(out), out, np.nan)


def metric_of(df: pd.DataFrame, name: str) -> float:
    """One metric of a run's per-instance table (all its loads), NaN where the table lacks it."""
    st = STATS[kind_of(df)].get(name)
    if st is None or not len(df):
        return float("nan")
    try:
        vals = st.value(df)
        mask = st.mask(df) if st.mask else None
    except KeyError:
        return float("nan")
    return float(reduce(vals, st, mask, np.arange(len(df))[None, :])[0])


def load_pool(df: pd.DataFrame, names: list[str], n_boot: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """``n_boot`` values of each metric in ``names`` on resamples (with replacement) of the run's
    test loads, the same resamples for every metric; a metric the table lacks is absent."""
    n = len(df)
    idx = rng.integers(0, n, size=(n_boot, n)) if n else np.zeros((n_boot, 0), int)
    out = {}
    for name in names:
        st = STATS[kind_of(df)].get(name)
        if st is None or not n:
            continue
        try:
            vals = st.value(df)
            mask = st.mask(df) if st.mask else None
        except KeyError:
            continue
        out[name] = reduce(vals, st, mask, idx)
    return out


def interval(per_seed: list[np.ndarray | float], n_boot: int, rng: np.random.Generator,
             level: float = 0.95) -> tuple[float, float]:
    """The two-stage bootstrap interval: ``per_seed`` holds, per seed, its pool of load-resample
    values (an array) or only its run's value (a float: that seed's loads are not resampled).
    NaN, NaN for fewer than two seeds or where every replicate is NaN."""
    k = len(per_seed)
    if k < 2:
        return float("nan"), float("nan")
    pools = [np.atleast_1d(np.asarray(p, float)) for p in per_seed]
    seeds = rng.integers(0, k, size=(n_boot, k))
    draws = np.empty((n_boot, k))
    for j, pool in enumerate(pools):
        hit = seeds == j
        draws[hit] = pool[rng.integers(0, len(pool), size=int(hit.sum()))]
    with np.errstate(invalid="ignore"), _quiet():
        reps = np.nanmean(draws, axis=1)
    if not np.isfinite(reps).any():
        return float("nan"), float("nan")
    a = (1 - level) / 2
    lo, hi = np.nanquantile(reps, [a, 1 - a])
    return float(lo), float(hi)


class _quiet:
    """Silence numpy's "mean of empty slice" for all-NaN replicates (they stay NaN)."""

    def __enter__(self):
        import warnings
        self._w = warnings.catch_warnings()
        self._w.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc):
        self._w.__exit__(*exc)


def aggregate(runs: pd.DataFrame, load_instances: Callable[[pd.Series], pd.DataFrame | None],
              metrics: list[str] | None = None, n_boot: int = 1000, seed: int = 0,
              level: float = 0.95) -> pd.DataFrame:
    """One row per point of ``runs`` (one row per run: :data:`POINT`, ``seed`` and its logged
    metrics): ``n_seeds``, ``seeds``, ``n_test``, ``interval`` (how it was obtained), and per
    metric the mean over seeds (``<m>``), the SD between seeds (``<m>_sd``, NaN for one seed) and
    the interval (``<m>_lo``, ``<m>_hi``).  A metric a run did not log is taken from its instances.
    Reproducible from ``seed`` for the same runs."""
    metrics = list(metrics or TABLE_METRICS)
    if not len(runs):
        return pd.DataFrame(columns=[*POINT, "n_seeds", "seeds", "n_test", "interval"])
    rng = np.random.default_rng(seed)
    rows = []
    for key, grp in runs.groupby(POINT, sort=True, dropna=False):
        grp = grp.sort_values("seed", key=lambda s: pd.to_numeric(s, errors="coerce"))
        k = len(grp)
        row = dict(zip(POINT, key))
        row.update(n_seeds=k, seeds=",".join(str(s) for s in grp["seed"]),
                   n_test=float(pd.to_numeric(grp.get("n_test"), errors="coerce").mean())
                   if "n_test" in grp else float("nan"))
        insts = [load_instances(r) if k > 1 else None for _, r in grp.iterrows()]
        have = sum(d is not None and len(d) > 0 for d in insts)
        row["interval"] = ("none (1 seed)" if k == 1 else "seeds x test loads" if have == k else
                           f"seeds only for {k - have} of {k} runs (instances missing)")
        pools = [load_pool(d, metrics, n_boot, rng) if d is not None and len(d) else {} for d in insts]
        for m in metrics:
            vals = []
            for (_, r), d in zip(grp.iterrows(), insts):
                v = pd.to_numeric(pd.Series([r.get(m)]), errors="coerce").iloc[0]
                if not np.isfinite(v) and d is not None:
                    v = metric_of(d, m)
                vals.append(float(v) if np.isfinite(v) else np.nan)
            arr = np.array(vals, float)
            if not np.isfinite(arr).any():
                continue
            with _quiet():
                row[m] = float(np.nanmean(arr))
                row[f"{m}_sd"] = float(np.nanstd(arr, ddof=1)) if np.isfinite(arr).sum() > 1 else np.nan
            per_seed = [v if _is_max(d, m) else p.get(m, v) for p, v, d in zip(pools, vals, insts)]
            row[f"{m}_lo"], row[f"{m}_hi"] = interval(per_seed, n_boot, rng, level)
        rows.append(row)
    return pd.DataFrame(rows)


def _is_max(df: pd.DataFrame | None, name: str) -> bool:
    """Whether ``name`` is a maximum over loads: its loads are not resampled (a resample's maximum
    never exceeds the run's, so the interval would sit below the estimate); seeds still are."""
    st = STATS[kind_of(df)].get(name) if df is not None else None
    return st is not None and st.reduce == "max"


def fmt(row: pd.Series | dict, m: str, nd: int = 4) -> str:
    """``mean [lo, hi]`` of metric ``m`` in an :func:`aggregate` row; the mean alone where there
    is no interval (one seed); ``-`` where there is no value."""
    x = row.get(m) if hasattr(row, "get") else None
    try:
        x = float(x)
    except (TypeError, ValueError):
        return "-"
    if not np.isfinite(x):
        return "-"
    lo, hi = row.get(f"{m}_lo", np.nan), row.get(f"{m}_hi", np.nan)
    try:
        lo, hi = float(lo), float(hi)
    except (TypeError, ValueError):
        lo = hi = np.nan
    if np.isfinite(lo) and np.isfinite(hi):
        return f"{x:.{nd}f} [{lo:.{nd}f}, {hi:.{nd}f}]"
    return f"{x:.{nd}f}"
