"""The leaderboard's figure (``fig_leaderboard``): one column of panels per network, one row per
metric (global rate, cost ratio, iteration and time ratios against flat), each method a point at
its mean over seeds with its 95 % interval as error bar; PNG, PDF and the CSV of the plotted data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from acopfbench.reporting.leaderboard import Leaderboard, finite, method_names

#: the figure's rows: (metric, axis label, reference line)
ROWS = [("global_rate", "global rate", 1.0), ("cost_ratio_mean", "cost ratio", 1.0),
        ("iter_ratio_vs_flat_median", "iterations: flat / method", 1.0),
        ("speedup_vs_flat_median", "time: flat / method", 1.0)]


def _data(lb: Leaderboard) -> pd.DataFrame:
    """One row per network, method, local fraction and metric: mean, lo, hi, seeds."""
    rows = []
    for _, p in lb.points.iterrows():
        for metric, _, _ in ROWS:
            v = p.get(metric)
            if finite(v):
                rows.append({"case": p.case, "method": p.method, "local_frac": p.local_frac, "metric": metric,
                             "mean": float(v), "lo": p.get(f"{metric}_lo"), "hi": p.get(f"{metric}_hi"),
                             "n_seeds": int(p.n_seeds)})
    return pd.DataFrame(rows)


def _readable_x(ax, min_span: float = 0.02) -> None:
    """No offset notation on the x axis, and at least ``min_span`` of it shown (a metric equal for
    every method, cost ratio 1.0000, would otherwise be drawn on an axis of width 1e-12)."""
    ax.ticklabel_format(axis="x", useOffset=False, style="plain")
    lo, hi = ax.get_xlim()
    if hi - lo < min_span:
        c = 0.5 * (lo + hi)
        ax.set_xlim(c - min_span / 2, c + min_span / 2)


def fig_leaderboard(lb: Leaderboard, out: Path) -> list[str]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = _data(lb)
    lf = min(set(lb.points.local_frac)) if len(lb.points) else 0.0
    labels = method_names(lb.runs)
    methods = lb.methods
    nets = lb.networks
    fig, axes = plt.subplots(len(ROWS), len(nets), figsize=(3.6 * len(nets), 1.0 + 0.32 * len(methods) * len(ROWS)),
                             squeeze=False, sharey=True)
    y = np.arange(len(methods))
    for j, net in enumerate(nets):
        for i, (metric, label, ref) in enumerate(ROWS):
            ax = axes[i][j]
            d = data[(data.case == net) & (data.metric == metric) & (data.local_frac == lf)] if len(data) else data
            for k, m in enumerate(methods):
                r = d[d.method == m] if len(d) else d
                if not len(r):
                    continue
                r = r.iloc[0]
                lo, hi = (r.lo, r.hi) if finite(r.lo) and finite(r.hi) else (r["mean"], r["mean"])
                ax.errorbar([r["mean"]], [k], xerr=[[r["mean"] - lo], [hi - r["mean"]]], fmt="o", ms=4, capsize=3,
                            color="C0" if m != "flat" else "0.4", mfc="white" if r.n_seeds < lb.min_seeds else None)
            ax.axvline(ref, color="0.75", lw=0.8, zorder=0)
            _readable_x(ax)
            ax.set_yticks(y)
            ax.set_yticklabels([labels.get(m, m) for m in methods], fontsize=7)
            ax.set_xlabel(label, fontsize=8)
            ax.tick_params(axis="x", labelsize=7)
            if i == 0:
                ax.set_title(net, fontsize=9)
    axes[0][0].set_ylim(len(methods) - 0.5, -0.5)
    fig.suptitle(f"Leaderboard, local_frac = {lf:.2f}: mean over seeds, {lb.level:.0%} intervals "
                 f"(open marker: fewer than {lb.min_seeds} seeds)", fontsize=9)
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "fig_leaderboard.png", dpi=150, bbox_inches="tight")
    fig.savefig(out / "fig_leaderboard.pdf", bbox_inches="tight")
    data.to_csv(out / "fig_leaderboard.csv", index=False)
    plt.close(fig)
    return ["fig_leaderboard.png", "fig_leaderboard.pdf", "fig_leaderboard.csv"]
