"""Metrics of a run from its per-instance records (:func:`acopfbench.bench.harness.evaluate`).

Each kind of method (``Method.kind``, :data:`KINDS`) has its metrics computed in one function:
``acopf`` (the final step is an ACOPF solve: :func:`acopf_metrics`) and ``power_flow`` (predicted
set-points recovered by an AC power flow, baker2020: :func:`power_flow_metrics`); the keys both
share come from :func:`common_metrics`.  Every key of ``metrics.json`` is documented once, in
:data:`KEYS` (``{b}`` stands for each paired baseline, ``flat``, ``default`` and ``random``).  Where both
``flat`` and ``default`` (IPOPT's own start) were run, the speed-ups are also quoted against the
better of the two (:func:`_best_baseline`).  "Converged"
means IPOPT's success status and a largest violation below the feasibility tolerance
(:attr:`acopfbench.opf.acopf.SolveResult.success`).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from acopfbench.core.tolerances import GLOBAL_RTOL, PF_FEASIBILITY_TOL
from acopfbench.opf.start import BASELINE_KINDS

#: The paired baselines a run may have (``solver.baselines``): the baseline starts themselves.
BASELINES = BASELINE_KINDS

#: The baselines the better of which ``speedup_vs_best_*`` is quoted against.
BEST_OF = ("flat", "default")

#: Every metric key, documented once.  Keys of one kind of method only say so; a key the other
#: kind does not compute is NaN there where listed by :data:`NAN_FOR_POWER_FLOW`.
KEYS: dict[str, str] = {
    # --- every kind (common_metrics) ------------------------------------------------------------
    "n_test": "number of test loads",
    "inference_time_s": "per-load inference time: the batched prediction over the test set / n (s)",
    "fallback_count": "test loads whose prediction held NaN or inf (acopf: solved from the flat start "
                      "instead; power_flow: not solved)",
    # --- meaning per kind -------------------------------------------------------------------------
    "cost_ratio_mean": "acopf: mean over converged loads of final cost / global cost of the load (a failed "
                       "solve is never averaged as a cost); power_flow: the paper's measure, mean over all "
                       "loads of the cost of the predicted pg / global cost (feasibility assumed)",
    "cost_ratio_max": "the maximum of the same ratios as cost_ratio_mean",
    "global_rate": f"share of all test loads at the global: acopf: converged with a cost at most {GLOBAL_RTOL:g} "
                   f"(relative) above the global label (or below it: see below_label); power_flow: a predicted "
                   f"cost within {GLOBAL_RTOL:g} of the global",
    "convergence_rate": "share of test loads whose final step converged (acopf: the ACOPF solve; power_flow: "
                        "the power flow)",
    # --- acopf kind (acopf_metrics) ---------------------------------------------------------------
    "below_label": f"converged loads more than {GLOBAL_RTOL:g} (relative) below their global label",
    "ipopt_iter_median": "median IPOPT iterations of the final step (NaN for power_flow)",
    "ipopt_iter_mean": "mean IPOPT iterations of the final step",
    "ipopt_time_median_s": "median IPOPT time of the final step, IPOPT's own wall time (s; NaN for power_flow)",
    "ipopt_time_mean_s": "mean IPOPT time of the final step (s; NaN for power_flow)",
    "{b}_convergence_rate": "share of test loads the paired baseline {b} solved",
    "{b}_global_rate": "share of test loads the paired baseline {b} solved to the global (as global_rate)",
    "{b}_ipopt_time_median_s": "median IPOPT time of the paired baseline {b} (s; also for power_flow)",
    "{b}_ipopt_iter_median": "median IPOPT iterations of the paired baseline {b}",
    "speedup_vs_{b}_mean": "mean over loads of t_{b} / t_method, t_method = IPOPT time + per-load inference "
                           "time (vs random: the paper's 'average relative speedup'; NaN for power_flow)",
    "speedup_vs_{b}_median": "median over loads of t_{b} / t_method (vs flat: NaN for power_flow)",
    "time_saving_vs_{b}_mean": "mean over loads of (t_{b} - t_method) / t_{b}",
    "iter_ratio_vs_{b}_median": "median over loads of {b} iterations / method iterations (at least 1) "
                                "(vs flat: NaN for power_flow)",
    "iter_ratio_vs_{b}_mean": "mean over loads of {b} iterations / method iterations (at least 1)",
    "best_baseline": "only where the baselines include flat and default: the one of the two with the lower "
                     "median IPOPT time over the test loads, 'flat' or 'default' (flat on a tie; a string, in "
                     "metrics.json only)",
    "best_baseline_is_default": "1.0 where best_baseline is 'default', 0.0 where it is 'flat' (the same choice "
                                "as a number, for MLflow)",
    "speedup_vs_best_median": "median over loads of t_best / t_method, t_best the IPOPT time of best_baseline on "
                              "the load (only where flat and default were run)",
    "speedup_vs_best_mean": "mean over loads of t_best / t_method (as speedup_vs_best_median)",
    # --- power_flow kind (power_flow_metrics) -----------------------------------------------------
    "pf_cost_ratio_mean": "mean over converged power flows of the cost after the power flow (the slack's real "
                          "output) / global cost",
    "pf_cost_ratio_max": "the maximum of the same ratios",
    "max_violation": "largest V, Qg, slack-Pg or line-limit violation over all loads (p.u.); NaN when a power "
                     "flow failed or was not run (its violation is infinite)",
    "max_violation_median": "median largest violation over converged power flows (p.u.)",
    "feasible_rate": f"share of test loads whose power flow converged with violations <= {PF_FEASIBILITY_TOL:g} p.u.",
    # --- the run (acopfbench.bench.experiment) ----------------------------------------------------------
    "train_time_s": "wall time of the method's fit (s)",
    "n_train": "training loads",
    "n_local_train": "training loads labelled with a strictly local solution",
    "dataset_samples": "loads in the dataset",
    "dataset_branches": "solution branches (nominal optima) of the dataset",
    "dataset_certified_share": "share of the dataset's global labels certified by the relaxation",
    "dataset_build_time_s": "time to build or read the dataset (s)",
    "run_time_s": "wall time of the run up to its metrics (s)",
    "train_<key>": "each number of the method's training info (e.g. train_val_loss, train_nn1_val_loss)",
}

#: The acopf keys a power_flow method reports as NaN (so that tables of both kinds line up).
NAN_FOR_POWER_FLOW = ("ipopt_iter_median", "ipopt_time_median_s", "ipopt_time_mean_s", "speedup_vs_random_mean",
                      "speedup_vs_flat_median", "iter_ratio_vs_flat_median")


def documented(key: str) -> bool:
    """Whether ``key`` is one of :data:`KEYS` (a ``{b}`` pattern for a baseline, ``train_<key>``)."""
    if key in KEYS or key.startswith("train_"):
        return True
    return any(key == k.format(b=b) for k in KEYS if "{b}" in k for b in BASELINES)


def _f(x) -> float:
    x = float(x)
    return x if np.isfinite(x) else float("nan")


def common_metrics(df: pd.DataFrame) -> dict:
    """``n_test``, ``inference_time_s``, ``fallback_count``."""
    n = len(df)
    return {"n_test": int(n),
            "inference_time_s": _f(df["inference_time_s"].mean()) if n else np.nan,
            "fallback_count": int(df["fallback"].sum()) if "fallback" in df else 0}


def acopf_metrics(df: pd.DataFrame) -> dict:
    """The metrics of a method whose final step is an ACOPF solve, with its paired baselines."""
    n = len(df)
    m = common_metrics(df)
    fg = df["f_global"].to_numpy(float)
    ok = df["success"].to_numpy(bool)
    ratio = df["objective"].to_numpy(float) / fg
    m["cost_ratio_mean"] = _f(np.mean(ratio[ok])) if ok.any() else np.nan
    m["cost_ratio_max"] = _f(np.max(ratio[ok])) if ok.any() else np.nan
    m["global_rate"] = float(np.mean(ok & (ratio <= 1 + GLOBAL_RTOL))) if n else np.nan
    m["below_label"] = int(np.sum(ok & (ratio < 1 - GLOBAL_RTOL)))
    m["convergence_rate"] = float(np.mean(ok)) if n else np.nan
    t = df["time_s"].to_numpy(float)
    it = df["iterations"].to_numpy(float)
    m["ipopt_iter_median"] = _f(np.median(it)) if n else np.nan
    m["ipopt_iter_mean"] = _f(np.mean(it)) if n else np.nan
    m["ipopt_time_median_s"] = _f(np.median(t)) if n else np.nan
    m["ipopt_time_mean_s"] = _f(np.mean(t)) if n else np.nan
    tm = t + df["inference_time_s"].to_numpy(float)
    for b in BASELINES:
        if f"{b}_time_s" in df:
            m.update(_paired(df, b, fg, tm, it))
    if all(f"{b}_time_s" in df for b in BEST_OF):
        best = _best_baseline(df)
        tb = df[f"{best}_time_s"].to_numpy(float)
        m["best_baseline"] = best
        m["best_baseline_is_default"] = float(best == "default")
        m["speedup_vs_best_median"] = _f(np.median(tb / tm)) if n else np.nan
        m["speedup_vs_best_mean"] = _f(np.mean(tb / tm)) if n else np.nan
    return m


def _best_baseline(df: pd.DataFrame) -> str:
    """The one of flat and default (:data:`BEST_OF`) with the lower median IPOPT time over the
    test loads (the first, flat, on a tie)."""
    med = {b: float(np.median(df[f"{b}_time_s"].to_numpy(float))) for b in BEST_OF}
    return min(BEST_OF, key=lambda b: med[b])


def _paired(df: pd.DataFrame, b: str, fg: np.ndarray, tm: np.ndarray, it: np.ndarray) -> dict:
    """The keys of baseline ``b`` against the method's times ``tm`` and iterations ``it``."""
    m = {}
    tb = df[f"{b}_time_s"].to_numpy(float)
    ib = df[f"{b}_iterations"].to_numpy(float)
    m[f"{b}_convergence_rate"] = float(df[f"{b}_success"].mean())
    rb = df[f"{b}_objective"].to_numpy(float) / fg
    okb = df[f"{b}_success"].to_numpy(bool)
    m[f"{b}_global_rate"] = float(np.mean(okb & (rb <= 1 + GLOBAL_RTOL)))
    m[f"{b}_ipopt_time_median_s"] = _f(np.median(tb))
    m[f"{b}_ipopt_iter_median"] = _f(np.median(ib))
    m[f"speedup_vs_{b}_mean"] = _f(np.mean(tb / tm))
    m[f"speedup_vs_{b}_median"] = _f(np.median(tb / tm))
    m[f"time_saving_vs_{b}_mean"] = _f(np.mean((tb - tm) / tb))
    m[f"iter_ratio_vs_{b}_median"] = _f(np.median(ib / np.maximum(it, 1)))
    m[f"iter_ratio_vs_{b}_mean"] = _f(np.mean(ib / np.maximum(it, 1)))
    return m


def power_flow_metrics(df: pd.DataFrame) -> dict:
    """The metrics of a method whose predicted set-points are recovered by an AC power flow."""
    n = len(df)
    m = common_metrics(df)
    fg = df["f_global"].to_numpy(float)
    ratio = df["predicted_cost"].to_numpy(float) / fg
    m["cost_ratio_mean"] = _f(np.mean(ratio))
    m["cost_ratio_max"] = _f(np.max(ratio))
    m["global_rate"] = float(np.mean(np.abs(ratio - 1) <= GLOBAL_RTOL))
    conv = df["pf_converged"].to_numpy(bool)
    m["convergence_rate"] = float(np.mean(conv))
    pfr = df["pf_cost"].to_numpy(float) / fg
    m["pf_cost_ratio_mean"] = _f(np.mean(pfr[conv])) if conv.any() else np.nan
    m["pf_cost_ratio_max"] = _f(np.max(pfr[conv])) if conv.any() else np.nan
    mv = df["max_violation"].to_numpy(float)
    m["max_violation"] = _f(np.max(mv)) if n else np.nan
    m["max_violation_median"] = _f(np.median(mv[conv])) if conv.any() else np.nan
    m["feasible_rate"] = float(np.mean(conv & (mv <= PF_FEASIBILITY_TOL)))
    for k in NAN_FOR_POWER_FLOW:
        m[k] = np.nan
    for b in BASELINES:
        if f"{b}_time_s" in df:
            m[f"{b}_ipopt_time_median_s"] = _f(df[f"{b}_time_s"].median())
    return m


#: Method kind (``Method.kind``) -> the function computing its metrics.
KINDS = {"acopf": acopf_metrics, "power_flow": power_flow_metrics}


def compute(df: pd.DataFrame, kind: str = "acopf") -> dict:
    """The metrics of a run whose method is of ``kind`` (:data:`KINDS`) from its per-instance table."""
    if kind not in KINDS:
        raise ValueError(f"unknown method kind {kind!r}; expected one of {', '.join(KINDS)}")
    return KINDS[kind](df)
