"""The paper's claims, and ours beside them (reports/NOTES.md, README Findings), each stated with
its interval over seeds and test loads, from the points of :func:`acopfbench.reporting.intervals.aggregate`.

A claim (:class:`Claim`) names a metric of one method on one network over a set of local
fractions and a verdict rule (:data:`VERDICTS`), which reads the intervals, not only the means:

* ``global``: "global at every local fraction": every point's lower interval end (its value for a
  one-seed point) at least :data:`GLOBAL_SHARE` (at most 1 % of the test loads off the global);
* ``rises``: "rises with the local fraction": every mean above the one before; whether the
  intervals of neighbouring fractions are disjoint is said too;
* ``quote``: a number quoted, no verdict.

A point the selection does not hold is said so ("not in this selection"), never filled in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from acopfbench.reporting.intervals import fmt

#: share of the test loads solved to the global above which "global" holds
GLOBAL_SHARE = 0.99


@dataclass(frozen=True)
class Claim:
    title: str                      # what is claimed, with the single-seed number it was quoted with
    case: str
    method: str
    metric: str
    local_fracs: tuple | None = None  # None: every local fraction the selection holds
    verdict: str = "quote"          # global | rises | quote
    nd: int = 3
    source: str = ""                # where it is claimed: the paper, or our NOTES.md / README


CLAIMS = [
    Claim("22-bus: Algorithm 1 at the global for every local fraction", "case22loop", "lagrangian", "global_rate",
          None, "global", 3, "paper (Fig. 5); NOTES.md 1: global rate 1.000 at 0, .25, .5, .75, 1"),
    Claim("22-bus: Algorithm 1's cost ratio", "case22loop", "lagrangian", "cost_ratio_mean", None, "quote", 4,
          "NOTES.md 1: 1.0000 at every fraction"),
    Claim("22-bus: the baseline's cost rises with the local fraction", "case22loop", "baker2020", "cost_ratio_mean",
          None, "rises", 4, "paper (Fig. 5); NOTES.md 1: 1.001, 1.126, 1.206, 1.239, 1.306"),
    Claim("22-bus: the baseline after its power flow", "case22loop", "baker2020", "pf_cost_ratio_mean", None, "quote",
          4, "NOTES.md 1: 1.000-1.036"),
    Claim("22-bus: direct regression with only local labels", "case22loop", "regression", "cost_ratio_mean", (1.0,),
          "quote", 4, "NOTES.md 1: 1.306"),
    Claim("118-bus: Algorithm 1 at the global for local fractions 0.5, 0.75, 1", "case118mod", "lagrangian",
          "global_rate", (0.5, 0.75, 1.0), "global", 3, "paper (Fig. 7); NOTES.md 2: 190/190 at 0.25, 0.5, 0.75, 1"),
    Claim("118-bus: the faithful Algorithm 1 with only global labels (0.747 at local_frac 0)", "case118mod",
          "lagrangian", "global_rate", (0.0,), "quote", 3, "NOTES.md 2, caveat 1; README Findings"),
    Claim("118-bus: the diffbound repair, global at 0, 0.5, 1", "case118mod", "lagrangian[diffbound]", "global_rate",
          None, "global", 3, "NOTES.md 2: 190/190 at 0, 0.5 and 1"),
    Claim("118-bus: the baseline's cost rises with the local fraction", "case118mod", "baker2020", "cost_ratio_mean",
          None, "rises", 4, "paper (Fig. 7); NOTES.md 2: 1.251, 1.397, 1.511"),
    Claim("39-bus: Algorithm 1's start against the random Gaussian start, mean time ratio (5.37x)", "case39",
          "lagrangian", "speedup_vs_random_mean", None, "quote", 3, "paper: 12 % faster; NOTES.md 3: 5.37"),
    Claim("39-bus: Algorithm 1 against flat, median iteration ratio (0.96)", "case39", "lagrangian",
          "iter_ratio_vs_flat_median", None, "quote", 2, "NOTES.md 3: 23 vs 22 iterations"),
    Claim("39-bus: relabelled learned start against flat, median iteration ratio (2.88)", "case39",
          "lagrangian_relabel", "iter_ratio_vs_flat_median", None, "quote", 2, "NOTES.md 3"),
    Claim("39-bus: relabelled learned start against flat, median time ratio (2.57)", "case39", "lagrangian_relabel",
          "speedup_vs_flat_median", None, "quote", 2, "NOTES.md 3"),
    Claim("39-bus: relabelled learned start's cost ratio (1.0000)", "case39", "lagrangian_relabel", "cost_ratio_mean",
          None, "quote", 4, "NOTES.md 3"),
    Claim("flat start's global rate (1.000 on every network)", "*", "lagrangian", "flat_global_rate", None, "global", 3,
          "NOTES.md 2, caveat 2"),
]


def _points(points: pd.DataFrame, c: Claim) -> pd.DataFrame:
    if not len(points):
        return points
    sel = points[(points.method == c.method) & ((points.case == c.case) | (c.case == "*"))]
    if c.local_fracs is not None:
        sel = sel[sel.local_frac.round(6).isin([round(x, 6) for x in c.local_fracs])]
    if c.metric in sel:
        sel = sel[np.isfinite(pd.to_numeric(sel[c.metric], errors="coerce"))]
    else:
        sel = sel.iloc[0:0]
    return sel.sort_values(["case", "local_frac"])


def _low(r) -> float:
    lo = r.get(f"{r['_m']}_lo", np.nan)
    return float(lo) if np.isfinite(lo) else float(r[r["_m"]])


def verdict(sel: pd.DataFrame, c: Claim) -> str:
    """The claim's verdict on its points (:data:`VERDICTS`), in words."""
    if c.verdict == "quote" or not len(sel):
        return ""
    m = c.metric
    if c.verdict == "global":
        lows = [_low(r) for _, r in sel.assign(_m=m).iterrows()]
        worst = int(np.argmin(lows))
        ok = min(lows) >= GLOBAL_SHARE
        return (f"**{'holds' if ok else 'does not hold'}**: lowest {'lower interval end' if sel.n_seeds.max() > 1 else 'value'} "
                f"{min(lows):.3f} (local fraction {sel.local_frac.iloc[worst]:.2f}"
                f"{', ' + sel.case.iloc[worst] if c.case == '*' else ''}), threshold {GLOBAL_SHARE}")
    if c.verdict == "rises":
        v = sel[m].to_numpy(float)
        if len(v) < 2:
            return "one local fraction only: no trend"
        up = bool(np.all(np.diff(v) > 0))
        lo = sel.get(f"{m}_lo", pd.Series(np.nan, index=sel.index)).to_numpy(float)
        hi = sel.get(f"{m}_hi", pd.Series(np.nan, index=sel.index)).to_numpy(float)
        if np.isfinite(lo).all() and np.isfinite(hi).all():
            disjoint = int(np.sum(lo[1:] > hi[:-1]))
            sep = f"; {disjoint} of {len(v) - 1} neighbouring intervals disjoint"
        else:
            sep = "; no intervals (one seed)"
        return f"**{'holds' if up else 'does not hold'}**: means {'rise' if up else 'do not rise'} monotonically{sep}"
    raise ValueError(f"unknown verdict {c.verdict!r}; expected global, rises or quote")


VERDICTS = ("global", "rises", "quote")


def claim_lines(points: pd.DataFrame, c: Claim) -> list[str]:
    sel = _points(points, c)
    head = f"- **{c.title}** ({c.source})"
    if not len(sel):
        return [f"{head}: not in this selection (no run of {c.method} on {c.case} with {c.metric}"
                f"{' at local fraction ' + ', '.join(f'{x:g}' for x in c.local_fracs) if c.local_fracs else ''})."]
    vals = "; ".join(f"{r.case + ' ' if c.case == '*' else ''}{r.local_frac:.2f}: {fmt(r, c.metric, c.nd)} "
                     f"(n={int(r.n_seeds)})" for _, r in sel.iterrows())
    v = verdict(sel, c)
    return [f"{head}: {c.metric} at local fraction {vals}" + (f". {v}." if v else ".")]


def claims_section(points: pd.DataFrame, level: float = 0.95, claims: list[Claim] | None = None) -> list[str]:
    """The section "Claims with their intervals" of REPORT.md."""
    many = len(points) and int(points.n_seeds.max()) > 1
    lines = ["## Claims with their intervals", "",
             (f"Each value: mean over the point's n seeds [{level:.0%} interval, bootstrap over seeds and test loads]; "
              "n=1: the run's value, no interval." if many else
              "One seed per point: values without intervals."), ""]
    for c in claims or CLAIMS:
        lines += claim_lines(points, c)
    return lines + [""]
