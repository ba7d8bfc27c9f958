"""The "At scale" figure: IPOPT time per test load of each start (flat, default, learned, oracle),
one panel per network, from the per-load table of ``benchmarks/bench_scale.py``.

:func:`fig_scale_time` writes ``fig_scale_time.png`` and the plotted data ``fig_scale_time.csv``.
"""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd

os.environ.setdefault("MPLBACKEND", "Agg")

#: plotted starts, in this order (the per-load table's ``start`` names) and their labels
STARTS = {"flat": "flat", "default": "default (IPOPT)", "learned_primal": "learned primal",
          "learned": "learned primal-dual", "oracle_primal": "oracle primal", "oracle": "oracle primal-dual"}
COLUMNS = ("network", "start", "sample", "time_s", "iterations", "success")


def fig_scale_time(per_load: pd.DataFrame, out_dir: str | Path, name: str = "fig_scale_time") -> list[Path]:
    """Box plots (log scale) of the IPOPT time per test load of each start, a panel per network;
    ``per_load`` has the columns :data:`COLUMNS`.  Returns the written paths (PNG, CSV)."""
    missing = [c for c in COLUMNS if c not in per_load.columns]
    if missing:
        raise ValueError(f"per-load table lacks column(s) {', '.join(missing)}; expected {', '.join(COLUMNS)}")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    nets = list(dict.fromkeys(per_load["network"]))
    fig, axes = plt.subplots(1, max(1, len(nets)), figsize=(4.2 * max(1, len(nets)), 3.8), squeeze=False)
    for ax, net in zip(axes[0], nets):
        d = per_load[per_load["network"] == net]
        starts = [s for s in STARTS if s in set(d["start"])]
        ax.boxplot([d.loc[d["start"] == s, "time_s"].to_numpy() for s in starts], showfliers=True)
        ax.set_xticks(range(1, len(starts) + 1), [STARTS[s] for s in starts], rotation=35, ha="right", fontsize=8)
        ax.set_yscale("log")
        ax.set_title(f"{net} ({d['sample'].nunique()} test loads)", fontsize=9)
        ax.set_ylabel("IPOPT time per load [s]")
        ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    png, csv = out_dir / f"{name}.png", out_dir / f"{name}.csv"
    fig.savefig(png, dpi=130)
    plt.close(fig)
    per_load.loc[:, list(COLUMNS)].to_csv(csv, index=False)
    return [png, csv]
