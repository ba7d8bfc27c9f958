"""Metrics of a run from its per-instance records (:func:`acopfbench.harness.evaluate`).

=========================  =====================================================================
``cost_ratio_mean/max``    final cost / global cost of the load, over converged instances only
                           (a failed solve is never averaged as a cost); baker2020: the paper's
                           measure, cost of the predicted pg / global cost, over all instances
``global_rate``            share of all test loads whose final solve converged with a cost within
                           1e-4 (relative) of the global label (or below it: see ``below_label``)
``convergence_rate``       share of test loads whose final solve converged
``ipopt_iter_median``      median IPOPT iterations of the final solve
``ipopt_time_*``           IPOPT's own wall time of the final solve (median, mean), seconds
``speedup_vs_random_mean`` mean over loads of t_random / t_method, the paper's "average relative
                           speedup"; t_method includes the method's per-load inference time
``speedup_vs_flat_median`` median over loads of t_flat / t_method (same t_method)
``iter_ratio_vs_flat_*``   median over loads of flat iterations / method iterations
``inference_time_s``       per-load inference time (batched prediction over the test set / n)
``fallback_count``         instances whose prediction held NaN or inf (solved from flat instead)
=========================  =====================================================================
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .tolerances import GLOBAL_RTOL, PF_FEASIBILITY_TOL  # noqa: F401  (GLOBAL_RTOL re-exported)


def _f(x) -> float:
    x = float(x)
    return x if np.isfinite(x) else float("nan")


def compute(df: pd.DataFrame, uses_ipopt: bool = True) -> dict:
    n = len(df)
    m: dict = {"n_test": int(n)}
    fg = df["f_global"].to_numpy(float)
    m["inference_time_s"] = _f(df["inference_time_s"].mean()) if n else np.nan
    m["fallback_count"] = int(df["fallback"].sum()) if "fallback" in df else 0
    if uses_ipopt:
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
        for b in ("flat", "random"):
            if f"{b}_time_s" not in df:
                continue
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
    else:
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
        for k in ("ipopt_iter_median", "ipopt_time_median_s", "ipopt_time_mean_s", "speedup_vs_random_mean",
                  "speedup_vs_flat_median", "iter_ratio_vs_flat_median"):
            m[k] = np.nan
        for b in ("flat", "random"):
            if f"{b}_time_s" in df:
                m[f"{b}_ipopt_time_median_s"] = _f(df[f"{b}_time_s"].median())
    return m
