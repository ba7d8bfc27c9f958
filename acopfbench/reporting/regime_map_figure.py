"""The regime map's figure (``regime_map``, PNG and PDF; its data is ``regime_map.csv``): one
column of panels per network, one row per local fraction (one panel per network where every run
has the same one).  x: the load factor (bin centres); left axis: each method's global rate per bin,
a line at the mean over seeds with its interval as a band (two-stage bootstrap over seeds and
loads; Wilson over the loads for a bin with one seed); right axis, grey bars: the share of the
bin's test loads with two optima or more, with its Wilson interval."""

from __future__ import annotations

from pathlib import Path

import numpy as np



def _colours(methods: list[str]) -> dict[str, tuple]:
    """One colour per method, the same in every panel (tab10, then tab20 for more methods)."""
    import matplotlib
    cmap = matplotlib.colormaps["tab10" if len(methods) <= 10 else "tab20"]
    return {m: cmap(i % cmap.N) for i, m in enumerate(methods)}


def fig_regime_map(rm, out: Path) -> list[str]:
    """The figure of ``rm`` (a :class:`acopfbench.reporting.regime_map.RegimeMap`, read through its
    methods: this module imports nothing of that one, which calls it) in ``out``; the files."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    d = rm.rows
    nets = rm.networks
    lfs = sorted(set(d.local_frac.dropna()))
    methods = list(dict.fromkeys(m for c in nets for m, _ in rm.series(c)))
    colour = _colours(methods)
    fig, axes = plt.subplots(len(lfs), len(nets), figsize=(4.4 * len(nets), 3.2 * len(lfs) + 1.2), squeeze=False,
                             sharey=True)
    for j, net in enumerate(nets):
        share = rm.share(net)
        x = 0.5 * (share.lf_lo.to_numpy(float) + share.lf_hi.to_numpy(float))
        width = float(np.min(share.lf_hi - share.lf_lo)) if len(share) else 0.0
        width = 0.9 * width if width > 0 else 0.01
        for i, lf in enumerate(lfs):
            ax = axes[i][j]
            pts = [(m, f) for m, f in rm.series(net) if f == lf]
            if not pts:
                ax.axis("off")
                ax.text(0.5, 0.5, f"{net}\nno runs at local_frac {lf:.2f}", ha="center", va="center", fontsize=8,
                        transform=ax.transAxes)
                continue
            twin = ax.twinx()
            v = share.value.to_numpy(float)
            err = np.vstack([v - share.lo.to_numpy(float), share.hi.to_numpy(float) - v])
            twin.bar(x, np.nan_to_num(v), width=width, color="0.6", alpha=0.3, zorder=0)
            twin.errorbar(x, v, yerr=np.clip(np.nan_to_num(err), 0, None), fmt="none", ecolor="0.45", elinewidth=0.8,
                          capsize=2)
            twin.set_ylim(-0.03, 1.03)
            twin.tick_params(axis="y", labelsize=7, colors="0.35")
            if j == len(nets) - 1:
                twin.set_ylabel("share with 2+ optima (bars)", fontsize=8, color="0.35")
            ax.set_zorder(twin.get_zorder() + 1)  # the methods' lines above the bars
            ax.patch.set_visible(False)
            for m, f in pts:
                r = rm.points(net, m, f)
                xm = 0.5 * (r.lf_lo.to_numpy(float) + r.lf_hi.to_numpy(float))
                y = np.ma.masked_invalid(r.value.to_numpy(float))
                ax.plot(xm, y, "o-", ms=3, lw=1.2, color=colour[m], label=rm.name(m))
                lo, hi = r.lo.to_numpy(float), r.hi.to_numpy(float)
                ok = np.isfinite(lo) & np.isfinite(hi)
                ax.fill_between(xm, np.where(ok, lo, np.nan), np.where(ok, hi, np.nan), color=colour[m], alpha=0.15,
                                lw=0, where=ok)
            ax.set_ylim(-0.03, 1.03)
            ax.set_title(f"{net}" + (f", local_frac {lf:.2f}" if len(lfs) > 1 else ""), fontsize=9)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.25, lw=0.5)
            if i == len(lfs) - 1:
                ax.set_xlabel("load factor (total load / nominal)", fontsize=8)
            if j == 0:
                ax.set_ylabel("global rate (lines)", fontsize=8)
    handles = [plt.Line2D([], [], color=colour[m], marker="o", ms=3, lw=1.2, label=rm.name(m))
               for m in methods]
    handles.append(Patch(color="0.6", alpha=0.3, label="share of test loads with 2+ optima"))
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 6), fontsize=7, frameon=False)
    fig.suptitle(f"Regime map: global rate per load-factor bin ({rm.n_bins} equal-width bins per network)\n"
                 f"lines: mean over seeds; bands: {rm.level:.0%} bootstrap over seeds x loads (Wilson over the loads "
                 f"where a bin has one seed); bars: share of test loads with 2+ optima, Wilson {rm.level:.0%}",
                 fontsize=8.5)
    rows_legend = -(-len(handles) // 6)
    fig.tight_layout(rect=(0, 0.04 + 0.025 * rows_legend, 1, 0.95))
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "regime_map.png", dpi=150, bbox_inches="tight")
    fig.savefig(out / "regime_map.pdf", bbox_inches="tight")
    plt.close(fig)
    return ["regime_map.png", "regime_map.pdf"]
