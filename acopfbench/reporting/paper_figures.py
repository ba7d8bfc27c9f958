"""The paper's figures from tracked runs (each as PNG and PDF with a CSV of the plotted data),
for :mod:`acopfbench.report`:

* ``fig_22bus_cost_ratio`` / ``fig_118bus_cost_ratio``: cost ratio against the share of local
  solutions (Figs. 5 and 7), :func:`fig_cost_ratio`;
* ``fig_39bus_ipopt_time``: IPOPT time per test instance, learned against random and flat
  (Fig. 6), :func:`fig_39_time`;
* ``fig_2bus_geometry``: L_rho (rho = 2) and L_mu at the local and the global multiplier over
  theta in [-pi, pi] (Fig. 2 of section IV), computed here (:class:`TwoBus`), not read from runs.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

os.environ.setdefault("MPLBACKEND", "Agg")
import logging  # noqa: E402

logging.getLogger("matplotlib").setLevel(logging.WARNING)


def instances(run: pd.Series, uri: str) -> pd.DataFrame | None:
    """The per-instance results of a run: from its run directory, else from MLflow's artifacts."""
    if isinstance(run.get("run_dir"), str) and (Path(run["run_dir"]) / "instances.parquet").exists():
        return pd.read_parquet(Path(run["run_dir"]) / "instances.parquet")
    try:
        import mlflow
        mlflow.set_tracking_uri(uri)
        p = mlflow.artifacts.download_artifacts(run_id=run["run_id"], artifact_path="instances.parquet")
        return pd.read_parquet(p)
    except Exception:
        return None


def _save(fig, data: pd.DataFrame, out: Path, name: str) -> list[str]:
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / f"{name}.png", dpi=150, bbox_inches="tight")
    fig.savefig(out / f"{name}.pdf", bbox_inches="tight")
    data.to_csv(out / f"{name}.csv", index=False)
    import matplotlib.pyplot as plt
    plt.close(fig)
    return [f"{name}.png", f"{name}.pdf", f"{name}.csv"]


def _fig_name(case: str) -> str:
    return {"case22loop": "fig_22bus_cost_ratio", "case118mod": "fig_118bus_cost_ratio"}.get(case, f"fig_{case}_cost_ratio")


def _no_runs(out: Path, name: str, title: str, what: str) -> list[str]:
    """The figure's file set when the selection holds no runs for it: a panel that says so and
    how to make them, and an empty CSV, so that a report always has the same files."""
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5.2, 3.0))
    ax.axis("off")
    ax.set_title(title)
    ax.text(0.5, 0.5, f"no tracked runs for this figure in the selection\n({what})\n"
            "run: python -m acopfbench -m experiment=paper", ha="center", va="center", fontsize=9)
    return _save(fig, pd.DataFrame(), out, name)


def _yerr(d: pd.DataFrame, m: str):
    """Error bars of metric ``m`` from its interval columns (none where a point has no interval)."""
    if f"{m}_lo" not in d or f"{m}_hi" not in d:
        return None
    lo = (d[m] - d[f"{m}_lo"]).to_numpy(float)
    hi = (d[f"{m}_hi"] - d[m]).to_numpy(float)
    if not (np.isfinite(lo).any() or np.isfinite(hi).any()):
        return None
    return np.vstack([np.nan_to_num(np.maximum(lo, 0)), np.nan_to_num(np.maximum(hi, 0))])


def _plot(ax, d: pd.DataFrame, m: str, st: str, color: str, label: str, **kw) -> None:
    """``m`` against local_frac, with its interval as error bars where the points have one."""
    ax.errorbar(d.local_frac, d[m], yerr=_yerr(d, m), fmt=st if len(d) > 1 else st[0], color=color, label=label,
                capsize=3, elinewidth=0.9, **kw)


def fig_cost_ratio(points: pd.DataFrame, case: str, out: Path, title: str) -> list[str]:
    """Cost ratio and global rate against the local fraction, one line per method, from the
    points of :func:`acopfbench.reporting.intervals.aggregate` (or one row per run): error bars are their
    intervals over seeds and test loads (none for a one-seed point)."""
    import matplotlib.pyplot as plt
    runs = points
    keep = runs.method.isin(["lagrangian", "baker2020", "regression"]) | runs.method.str.startswith("lagrangian[") \
        if len(runs) else None
    sub = runs[(runs.case == case) & keep] if len(runs) else runs
    if not len(sub):
        return _no_runs(out, _fig_name(case), title, f"{case}: lagrangian / baker2020 runs")
    cols = ["method", "local_frac", "n_seeds"]
    for m in ("cost_ratio_mean", "cost_ratio_max", "global_rate", "pf_cost_ratio_mean", "max_violation"):
        cols += [m, f"{m}_lo", f"{m}_hi"]
    cols.append("n_test")
    data = sub[[c for c in cols if c in sub]].sort_values(["method", "local_frac"])
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(5.4, 5.0), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    styles = {"lagrangian": ("o-", "C0", "Algorithm 1 (final IPOPT cost)"),
              "baker2020": ("s-", "C3", "Baker 2020: predicted Pg cost (paper's measure)")}
    for k, m in enumerate(sorted(set(data.method) - set(styles))):
        styles[m] = ("^-", f"C{k + 4}", m.replace("lagrangian", "Algorithm 1").replace("regression",
                                                                                      "direct regression"))
    for m, (st, c, lab) in styles.items():
        d = data[data.method == m]
        if not len(d):
            continue
        _plot(ax, d, "cost_ratio_mean", st, c, lab)
        if m != "baker2020" and "global_rate" in d:
            _plot(ax2, d, "global_rate", st, c, lab)
    d = data[data.method == "baker2020"]
    if len(d) and "pf_cost_ratio_mean" in d:
        _plot(ax, d, "pf_cost_ratio_mean", "s--", "C3", "Baker 2020 after power flow (slack's real output)", alpha=0.5)
    if "n_seeds" in data and data.n_seeds.nunique() > 1:  # a partial sweep: say which points have fewer seeds
        for r in data[data.n_seeds < data.n_seeds.max()].itertuples():
            ax.annotate(f"n={r.n_seeds}", (r.local_frac, r.cost_ratio_mean), fontsize=6, xytext=(3, 3),
                        textcoords="offset points")
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    ax.ticklabel_format(axis="y", useOffset=False)
    y0, y1 = ax.get_ylim()
    if y1 - y0 < 0.02:  # all at the global: a readable span around 1, not 1e-12 ticks
        ax.set_ylim(min(y0, 1.0) - 0.01, max(y1, 1.0) + 0.01)
    ax.set_ylabel("cost / global optimum\n(converged test loads)")
    n = sorted({int(x) for x in data.get("n_seeds", pd.Series([1]))})
    ax.set_title(title + (f"\nmean over {'-'.join(map(str, (n[0], n[-1])) if len(n) > 1 else str(n[0]))} seeds, "
                          "95 % intervals" if n and n[-1] > 1 else ""), fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    ax2.set_ylim(-0.05, 1.05)
    ax2.set_ylabel("share of test loads\nsolved to the global")
    ax2.set_xlabel("share of strictly local solutions in the training set")
    ax2.grid(alpha=0.3)
    return _save(fig, data, out, _fig_name(case))


#: the 39-bus figure's starts: (method run, which time of its instances, label, colour)
STARTS_39 = [("random", "random_time_s", "random Gaussian start", "C3"),
             ("flat", "flat_time_s", "flat start", "0.5"),
             ("lagrangian", "time_s", "Algorithm 1 start", "C0"),
             ("lagrangian_relabel", "time_s", "relabelled learned start", "C2")]


def fig_39_time(runs: pd.DataFrame, uri: str, out: Path, n_boot: int = 1000, level: float = 0.95,
                seed: int = 0) -> list[str]:
    """IPOPT time per test instance (panel a: the lowest seed, as the paper's Fig. 6) and the mean
    time per load of each start with its interval over seeds and test loads (panel b; the random
    and flat starts are the paired baselines of the Algorithm 1 runs).  The CSV holds every seed's
    instances; ``fig_39bus_ipopt_time_means.csv`` the bars."""
    import matplotlib.pyplot as plt

    from acopfbench.reporting.intervals import interval, load_pool
    sub = runs[(runs.case == "case39") & runs.method.isin(["lagrangian", "lagrangian_relabel"])] if len(runs) else runs
    frames = []
    for _, r in sub.iterrows():
        df = instances(r, uri)
        if df is None:
            continue
        frames.append(pd.DataFrame({"seed": r.get("seed", 0), "instance": df.instance, "method": r.method,
                                    "time_s": df.time_s, "inference_time_s": df.inference_time_s,
                                    "random_time_s": df.random_time_s, "flat_time_s": df.flat_time_s,
                                    "iterations": df.iterations, "random_iterations": df.random_iterations,
                                    "flat_iterations": df.flat_iterations}))
    if not frames:
        return _no_runs(out, "fig_39bus_ipopt_time", "39-bus: IPOPT time per instance",
                        "case39: lagrangian / lagrangian_relabel runs")
    data = pd.concat(frames, ignore_index=True)
    rng = np.random.default_rng(seed)
    bars = []
    for method, col, label, color in STARTS_39:
        src = method  # the paired random and flat baselines: those of the Algorithm 1 runs
        if method in ("random", "flat"):
            src = "lagrangian" if (data.method == "lagrangian").any() else data.method.iloc[0]
        per_seed, means = [], []
        for _, d in data[data.method == src].groupby("seed"):
            t = d[col].to_numpy(float) + (d.inference_time_s.to_numpy(float) if col == "time_s" else 0.0)
            per_seed.append(load_pool(pd.DataFrame({"time_s": t, "inference_time_s": 0.0}), ["time_mean_s"], n_boot,
                                      rng)["time_mean_s"])
            means.append(float(t.mean()))
        if not per_seed:
            continue
        lo, hi = interval(per_seed, n_boot, rng, level)
        bars.append({"start": label, "from_runs": src, "n_seeds": len(per_seed), "time_mean_ms": 1e3 * np.mean(means),
                     "time_mean_ms_lo": 1e3 * lo, "time_mean_ms_hi": 1e3 * hi, "color": color})
    bars = pd.DataFrame(bars)
    fig, (ax, axb) = plt.subplots(1, 2, figsize=(9.6, 3.6), gridspec_kw={"width_ratios": [2.2, 1]})
    s0 = data.seed.min()
    first = data[data.seed == s0]
    base = first[first.method == ("lagrangian" if (first.method == "lagrangian").any() else first.method.iloc[0])]
    ax.plot(base.instance, 1e3 * base.random_time_s, color="C3", lw=0.9, label="random Gaussian start")
    ax.plot(base.instance, 1e3 * base.flat_time_s, color="0.5", lw=0.9, label="flat start")
    for m, c in (("lagrangian", "C0"), ("lagrangian_relabel", "C2")):
        d = first[first.method == m]
        if len(d):
            ax.plot(d.instance, 1e3 * (d.time_s + d.inference_time_s), color=c, lw=0.9,
                    label={"lagrangian": "Algorithm 1 start", "lagrangian_relabel": "relabelled learned start"}[m])
    ax.set_xlabel(f"test instance (seed {s0})")
    ax.set_ylabel("IPOPT time (+ inference) [ms]")
    ax.set_title("39-bus: IPOPT time per instance", fontsize=10)
    ax.set_yscale("log")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    if len(bars):
        err = np.vstack([np.nan_to_num(bars.time_mean_ms - bars.time_mean_ms_lo),
                         np.nan_to_num(bars.time_mean_ms_hi - bars.time_mean_ms)])
        axb.bar(range(len(bars)), bars.time_mean_ms, yerr=err, color=list(bars.color), capsize=4)
        axb.set_xticks(range(len(bars)))
        axb.set_xticklabels([s.replace(" start", "").replace("relabelled learned", "relabelled") for s in bars.start],
                            rotation=30, ha="right", fontsize=7)
        k, k0 = int(bars.n_seeds.max()), int(bars.n_seeds.min())
        axb.set_title(f"mean per load, {k0 if k0 == k else f'{k0}-{k}'} seed{'s' * (k > 1)}"
                      + (f", {level:.0%} interval" if k > 1 else ""), fontsize=9)
        for i, n in enumerate(bars.n_seeds):
            if n < k:  # a partial sweep: the bar's own number of seeds
                axb.annotate(f"n={n}", (i, bars.time_mean_ms.iloc[i]), ha="center", va="bottom", fontsize=7,
                             xytext=(0, 2), textcoords="offset points")
        axb.set_ylabel("IPOPT time (+ inference) [ms]")
        axb.grid(alpha=0.3, axis="y")
        out.mkdir(parents=True, exist_ok=True)
        bars.drop(columns=["color"]).to_csv(out / "fig_39bus_ipopt_time_means.csv", index=False)
    return _save(fig, data, out, "fig_39bus_ipopt_time")


@dataclass
class TwoBus:
    """The 2-bus example of section IV: slack generator at bus 1, load l at bus 2 (angle -theta),
    line admittance g - jb, |V| = 1, cost c(P) = c1 P + c2 P^2 of the generation
    P(theta) = g - g cos(theta) + b sin(theta), balance h(theta) = l + g - g cos(theta) - b sin(theta)."""

    g: float = 1.0
    b: float = 4.0
    load: float = 1.5
    c1: float = 1.0
    c2: float = 0.5

    def P(self, th):
        return self.g - self.g * np.cos(th) + self.b * np.sin(th)

    def h(self, th):
        return self.load + self.g - self.g * np.cos(th) - self.b * np.sin(th)

    def cost(self, th):
        p = self.P(th)
        return self.c1 * p + self.c2 * p**2

    def solutions(self):
        """The two roots of h(theta) = 0 in (-pi, pi], with their multipliers mu from
        stationarity c'(P) P'(theta) + mu h'(theta) = 0, sorted by cost (global first)."""
        r = np.hypot(self.g, self.b)
        phi = np.arctan2(self.b, self.g)
        a = np.arccos(np.clip((self.load + self.g) / r, -1, 1))
        out = []
        for th in (phi - a, phi + a):
            th = float(np.angle(np.exp(1j * th)))
            dp = self.g * np.sin(th) + self.b * np.cos(th)
            dh = self.g * np.sin(th) - self.b * np.cos(th)
            mu = -(self.c1 + 2 * self.c2 * self.P(th)) * dp / dh
            out.append((self.cost(th), th, mu))
        return sorted(out)

    def L_rho(self, th, rho=2.0):
        return self.cost(th) + 0.5 * rho * self.h(th) ** 2

    def L_mu(self, th, mu):
        return self.cost(th) + mu * self.h(th)


def fig_2bus(out: Path, tb: TwoBus | None = None) -> tuple[list[str], dict]:
    import matplotlib.pyplot as plt
    tb = tb or TwoBus()
    th = np.linspace(-np.pi, np.pi, 2001)
    (fg, thg, mug), (fl, thl, mul) = tb.solutions()
    data = pd.DataFrame({"theta": th, "L_rho": tb.L_rho(th), "L_mu_local": tb.L_mu(th, mul),
                         "L_mu_global": tb.L_mu(th, mug)})
    argmin_local = float(th[np.argmin(data.L_mu_local)])
    argmin_global = float(th[np.argmin(data.L_mu_global)])
    fig, ax = plt.subplots(figsize=(5.2, 3.6))
    ax.plot(th, data.L_rho, "C0", label=r"$\mathcal{L}_\rho$, $\rho=2$")
    ax.plot(th, data.L_mu_local, "C3", label=r"$\mathcal{L}_\mu$ at the strict local multiplier")
    ax.plot(th, data.L_mu_global, "k", label=r"$\mathcal{L}_\mu$ at the global multiplier")
    for t, lab, c in ((thg, "global", "k"), (thl, "local", "C3")):
        ax.axvline(t, color=c, ls=":", lw=0.8)
        ax.annotate(lab, (t, ax.get_ylim()[1]), fontsize=7, ha="center", va="top")
    ax.set_xlabel(r"$\theta$ [rad]")
    ax.set_ylabel("value")
    ax.set_title(f"2-bus geometry (g={tb.g}, b={tb.b}, l={tb.load})")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)
    ax.grid(alpha=0.3)
    files = _save(fig, data, out, "fig_2bus_geometry")
    info = {"theta_global": thg, "theta_local": thl, "mu_global": mug, "mu_local": mul, "cost_global": fg,
            "cost_local": fl, "argmin_L_mu_local": argmin_local, "argmin_L_mu_global": argmin_global,
            "params": tb.__dict__}
    return files, info
