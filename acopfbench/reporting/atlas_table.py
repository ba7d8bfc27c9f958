"""The local-optima atlas: every network of the Bukhsh et al. archive through the whole pipeline.

    python -m acopfbench -m experiment=atlas                    # the runs (conf/experiment/atlas.yaml)
    python -m acopfbench.atlas [tracking.uri=sqlite:///runs/mlflow.db] [report.sweep=<parent>[,<parent>]]
                               [report.out_dir=reports] [certify=false]

Reads the atlas's job runs (:func:`acopfbench.reporting.atlas_inputs.load_runs`: the latest FINISHED or FAILED
run per network, method and local fraction of the sweeps of ``experiment=atlas``, or of the sweeps
named) and writes ``ATLAS.md`` and ``fig_atlas_global_rate.{png,pdf,csv}`` to ``report.out_dir``:

* per network: buses, the optima discovery found against the archive's count and their spread,
  whether the global is certified at nominal load (:func:`~acopfbench.reporting.atlas_inputs.certify_nominal`),
  the flat start's global rate, and the commit that the runs (and so discovery) used;
* per network and method: global rate and cost ratio at local_frac 0 and 1 (a failed run by its
  error), and lagrangian_relabel's median IPOPT time against the flat start's;
* every run where a method fails (a FAILED job, a global rate under 0.9 or a convergence rate
  under 0.95; baker2020: power flow converged on under 95 % of the loads or a predicted cost ratio
  more than 1 % from 1), with its numbers.

What follows the line :data:`KEEP_MARK` in an existing ``ATLAS.md`` (the hand-written findings:
where and why a method fails) is kept when the file is rewritten.
"""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd

from acopfbench.reporting import atlas_inputs as ar
from acopfbench.core.errors import ReportError

os.environ.setdefault("MPLBACKEND", "Agg")
logging.getLogger("matplotlib").setLevel(logging.WARNING)
log = logging.getLogger(__name__)

KEEP_MARK = "<!-- hand-written findings below: kept when acopfbench.atlas rewrites this file -->"
FIGURE = "fig_atlas_global_rate"
#: A run "fails" on a network below these rates (listed in the report with its numbers).
FAIL_GLOBAL_RATE, FAIL_CONVERGENCE_RATE = 0.9, 0.95
#: baker2020 (whose final step is a power flow) fails where fewer than 95 % of its power flows
#: converge or its predicted cost ratio is more than 1 % from 1.
FAIL_BAKER_COST = 0.01
LOCAL_FRACS = (0.0, 1.0)


# ------------------------------------------------------------------------------------------------
# tables
# ------------------------------------------------------------------------------------------------

def network_table(runs: pd.DataFrame, certify: bool = True) -> pd.DataFrame:
    """One row per network of the runs (in :data:`~acopfbench.reporting.atlas_inputs.NETWORKS` order, then any
    other): buses, optima and spread found against the archive, certificate, flat global rate."""
    order = [n for n in ar.NETWORKS if n in set(runs.network)] + sorted(set(runs.network) - set(ar.NETWORKS))
    rows = []
    for name in order:
        sub = runs[runs.network == name]
        arch = ar.ARCHIVE.get(name)
        disc = ar.discovery_record(sub)
        mods = sub.modify.iloc[0] if "modify" in sub else None
        row = {"network": name, "as_described": ar.AS_DESCRIBED.get(name, "the file's (the archive's words agree)"),
               "buses": np.nan, "archive_optima": arch.n_optima if arch else np.nan,
               "archive_spread_pct": arch.spread_pct if arch and arch.spread_pct is not None else np.nan,
               "found_optima": disc.n_optima if disc else np.nan, "found_spread_pct": disc.spread_pct if disc else np.nan,
               "found_objectives": ", ".join(f"{o:.2f}" for o in disc.objectives) if disc else "",
               "discovery_starts": disc.starts if disc else np.nan, "discovery_converged": disc.converged if disc else np.nan,
               "discovery_time_s": disc.time_s if disc else np.nan,
               "flat_global_rate": ar.metric(sub, "flat", 0.0, "global_rate"),
               "certified": "", "cert_gap": np.nan, "cert_kind": "", "commit": ar.discovery_version(sub),
               "dataset_build_s": float(pd.to_numeric(sub.get("dataset_build_time_s"), errors="coerce").max())}
        try:
            row["buses"] = ar.load_network(sub.case.iloc[0], mods).n_bus
        except Exception as exc:  # a file moved since the run: say so, keep the row
            log.warning("atlas: cannot read %s for its bus count: %s", sub.case.iloc[0], exc)
        if certify and disc and disc.objectives:
            c = ar.certify_nominal(sub.case.iloc[0], min(disc.objectives), mods)
            row.update(certified="yes" if c.certified else "no", cert_gap=c.gap, cert_kind=c.kind)
        g = ar.global_result(name)
        row["global_solver"] = (f"{'proved' if g['proved'] else 'open'}: lower {g['lower_bound']:.2f}, gap "
                                f"{g['gap']:.1e}, {g['time_s']:.0f} s, {g['scip_version']}" if g else "not run")
        rows.append(row)
    return pd.DataFrame(rows)


def method_table(runs: pd.DataFrame) -> pd.DataFrame:
    """Long table: network, method, local_frac, status, global_rate, cost_ratio_mean,
    convergence_rate, flat_global_rate (the paired flat start's), error."""
    keys = ["global_rate", "cost_ratio_mean", "convergence_rate", "flat_global_rate", "pf_cost_ratio_mean",
            "feasible_rate", "n_test", "n_train", "fallback_count"]
    cols = ["network", "method", "local_frac", "status", "error"]
    out = runs[[c for c in cols + keys if c in runs]].copy()
    for k in keys:
        if k not in out:
            out[k] = np.nan
    return out


def relabel_table(runs: pd.DataFrame) -> pd.DataFrame:
    """lagrangian_relabel's median IPOPT time against the paired flat start's, per network and
    local fraction (the same test loads, the same IPOPT options)."""
    rows = []
    rel = runs[runs.method == "lagrangian_relabel"]
    rel = rel.assign(_order=rel.network.map({n: i for i, n in enumerate(ar.NETWORKS)}).fillna(len(ar.NETWORKS)))
    for (_, name, lf), sub in rel.groupby(["_order", "network", "local_frac"]):
        r = sub.iloc[-1]
        rows.append({"network": name, "local_frac": lf, "status": r.status,
                     "ipopt_time_median_s": r.get("ipopt_time_median_s", np.nan),
                     "flat_ipopt_time_median_s": r.get("flat_ipopt_time_median_s", np.nan),
                     "speedup_vs_flat_median": r.get("speedup_vs_flat_median", np.nan),
                     "ipopt_iter_median": r.get("ipopt_iter_median", np.nan),
                     "flat_ipopt_iter_median": r.get("flat_ipopt_iter_median", np.nan),
                     "global_rate": r.get("global_rate", np.nan)})
    return pd.DataFrame(rows)


def failures(runs: pd.DataFrame) -> list[str]:
    """One line per run where a method fails on a network, with its numbers: a FAILED job (its
    error), a global rate under :data:`FAIL_GLOBAL_RATE` or a convergence rate under
    :data:`FAIL_CONVERGENCE_RATE`."""
    out = []
    order = {n: i for i, n in enumerate(ar.NETWORKS)}
    for _, r in runs.sort_values(["network", "method", "local_frac"], key=lambda s: s.map(order) if s.name == "network"
                                 else s).iterrows():
        where = f"{r.network} {r.method} local_frac={r.local_frac:g}"
        if r.status != "FINISHED":
            out.append(f"{where}: {r.status}: {str(r.error).splitlines()[0][:300] if r.error else 'no error recorded'}")
            continue
        g, c, cr = _num(r, "global_rate"), _num(r, "convergence_rate"), _num(r, "cost_ratio_mean")
        if r.method == "baker2020":  # its global rate is its predicted cost's: judged by the power flow
            failed = c < FAIL_CONVERGENCE_RATE or not abs(cr - 1) <= FAIL_BAKER_COST
        else:
            failed = g < FAIL_GLOBAL_RATE or c < FAIL_CONVERGENCE_RATE
        if failed:
            extra = [f"global rate {g:.3f}", f"convergence {c:.3f}", f"cost ratio {cr:.4f}"]
            if np.isfinite(_num(r, "flat_global_rate")):
                extra.append(f"flat start's global rate {_num(r, 'flat_global_rate'):.3f}")
            if np.isfinite(_num(r, "pf_cost_ratio_mean")):
                extra.append(f"power-flow cost ratio {_num(r, 'pf_cost_ratio_mean'):.4f}")
            if _num(r, "fallback_count") > 0:
                extra.append(f"{int(_num(r, 'fallback_count'))} NaN predictions")
            extra.append(f"{int(_num(r, 'n_test'))} test loads, {int(_num(r, 'n_train'))} training")
            why = ar.instance_summary(r.get("run_dir")) if r.method != "baker2020" else ""
            if why:
                extra.append(why)
            out.append(f"{where}: " + ", ".join(extra))
    return out


def _num(r, key) -> float:
    try:
        v = float(r.get(key, np.nan))
    except (TypeError, ValueError):
        return float("nan")
    return v


# ------------------------------------------------------------------------------------------------
# figure and markdown
# ------------------------------------------------------------------------------------------------

def fig_global_rate(mt: pd.DataFrame, networks: list[str], out: Path) -> list[str]:
    """The methods' global rates across networks, one panel per local fraction; a failed run as
    a cross at -0.05.  Writes PNG, PDF and the plotted data as CSV."""
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(LOCAL_FRACS), 1, figsize=(max(8.0, 0.9 * len(networks) + 2), 7.0), sharex=True)
    methods = [m for m in ar.METHODS if m in set(mt.method)] + sorted(set(mt.method) - set(ar.METHODS))
    width = 0.8 / max(1, len(methods))
    rows = []
    for ax, lf in zip(np.atleast_1d(axes), LOCAL_FRACS):
        for k, m in enumerate(methods):
            # flat and random do not train: their one run (local_frac 0) is shown in both panels
            sel = mt[(mt.method == m) & np.isclose(mt.local_frac, 0.0 if m in ("flat", "random") else lf)]
            xs, ys, xf = [], [], []
            for i, n in enumerate(networks):
                s = sel[sel.network == n]
                if not len(s):
                    continue
                x = i - 0.4 + (k + 0.5) * width
                if s.iloc[-1].status == "FINISHED":
                    xs.append(x)
                    ys.append(float(s.iloc[-1].global_rate))
                else:
                    xf.append(x)
                rows.append({"local_frac": lf, "network": n, "method": m, "status": s.iloc[-1].status,
                             "global_rate": float(s.iloc[-1].global_rate) if s.iloc[-1].status == "FINISHED" else np.nan})
            color = f"C{k}"
            ax.bar(xs, ys, width=width, color=color, label=m)
            ax.plot(xs, ys, "_", color=color, ms=6, mew=2)  # a zero rate stays visible
            if xf:
                ax.plot(xf, [-0.05] * len(xf), "x", color=color, ms=7, mew=2)
        ax.set_ylim(-0.1, 1.05)
        ax.set_ylabel("global rate")
        ax.set_title(f"training labels: local_frac = {lf:g} (bar: global rate, a dash marks 0; x: run failed; flat, random: no training)", fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    ax.set_xticks(range(len(networks)))
    ax.set_xticklabels(networks, rotation=30, ha="right")
    np.atleast_1d(axes)[0].legend(ncol=4, fontsize=7, loc="lower left", bbox_to_anchor=(0, 1.12))
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / f"{FIGURE}.png", dpi=150, bbox_inches="tight")
    fig.savefig(out / f"{FIGURE}.pdf", bbox_inches="tight")
    plt.close(fig)
    pd.DataFrame(rows).to_csv(out / f"{FIGURE}.csv", index=False)
    return [f"{FIGURE}.png", f"{FIGURE}.pdf", f"{FIGURE}.csv"]


def _f(x, fmt="{:.3f}") -> str:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return str(x) if x else "-"
    return fmt.format(x) if np.isfinite(x) else "-"


def _cell(mt: pd.DataFrame, n: str, m: str, key: str, fmt: str) -> str:
    """``lf0 / lf1`` of one metric; FAILED for a failed run, - where not run."""
    parts = []
    for lf in ((0.0,) if m in ("flat", "random") else LOCAL_FRACS):
        s = mt[(mt.network == n) & (mt.method == m) & np.isclose(mt.local_frac, lf)]
        if not len(s):
            parts.append("-")
        elif s.iloc[-1].status != "FINISHED":
            err = str(s.iloc[-1].error).split(":")[0] or s.iloc[-1].status
            parts.append(f"**{err}**")
        else:
            parts.append(_f(s.iloc[-1][key], fmt))
    return " / ".join(parts)


def markdown(nt: pd.DataFrame, mt: pd.DataFrame, rt: pd.DataFrame, fails: list[str], header: dict) -> str:
    L = ["# The local-optima atlas", "",
         f"Generated by `python -m acopfbench.atlas {header['args']}` at {header['date']} from the "
         f"MLflow store `{header['uri']}` ({header['n_runs']} runs of sweeps {header['sweeps']}). The runs: "
         "`python -m acopfbench -m experiment=atlas` (`conf/experiment/atlas.yaml`: 300 loads per network, "
         "270 for training and 30 for test, less the loads without a global label, the test count per run "
         "in `fig_atlas_methods.csv`; at most 200 epochs, paired baseline flat, seed 0).", "",
         "## Networks", "",
         "Optima and spread (worst over global) found by discovery at nominal load against the archive's "
         "(`acopfbench/reporting/atlas_inputs.py` ARCHIVE, sources there); *certified*: the global found is proved "
         "optimal at nominal load (rigorous bound from `acopfbench.certify.certificate.Certifier`, SOC then chordal SDP; "
         "gap <= 1e-4); *global solver*: SCIP's spatial branch-and-bound on the rectangular-voltage QCQP at nominal load "
         "(`benchmarks/bench_global.py`, its records in `benchmarks/RESULTS_global.json`: proved lower bound, gap to the best "
         "optimum found, time; run where the chordal SDP does not certify); *flat*: the flat start's global rate over the test loads; *dataset*: the time to build "
         "its dataset (discovery, 300 labelled loads, Lagrangian targets); *commit*: that of the network's "
         "first run, which built its dataset, and the last commit before it that changed discovery.", "",
         "| network | network as | buses | optima found / archive | spread found / archive (%) | global certified (gap, relaxation) "
         "| global solver at nominal load | flat start global rate | discovery: starts, converged, time (s) | dataset (s) "
         "| optima found ($/h) | commit |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for _, r in nt.iterrows():
        cert = f"{r.certified} ({_f(r.cert_gap, '{:.1e}')}, {r.cert_kind})" if r.certified else "not computed"
        L.append(f"| {r.network} | {r.as_described} | {_f(r.buses, '{:.0f}')} | {_f(r.found_optima, '{:.0f}')} / "
                 f"{_f(r.archive_optima, '{:.0f}')} | {_f(r.found_spread_pct, '{:.2f}')} / "
                 f"{_f(r.archive_spread_pct, '{:.2f}')} | {cert} | {r.global_solver} | {_f(r.flat_global_rate)} | "
                 f"{_f(r.discovery_starts, '{:.0f}')}, {_f(r.discovery_converged, '{:.0f}')}, "
                 f"{_f(r.discovery_time_s, '{:.1f}')} | {_f(r.dataset_build_s, '{:.0f}')} | {r.found_objectives or '-'} | {r.commit} |")
    methods = [m for m in ar.METHODS if m in set(mt.method)]
    for title, key, fmt in (("Global rate", "global_rate", "{:.2f}"), ("Cost ratio", "cost_ratio_mean", "{:.4f}")):
        L += ["", f"## {title} per method (local_frac 0 / 1)", "",
              ("Share of the test loads ending at the global optimum (within 1e-4; baker2020: its predicted "
               "Pg's cost within 1e-4 of the global's, before any power flow)" if key == "global_rate" else
               "Mean final cost over the global label's, over converged loads (baker2020: the cost of its "
               "predicted Pg, the paper's measure)")
              + "; flat and random do not train (one run); **DatasetError** etc.: the run failed (see below).", "",
              "| network | " + " | ".join(methods) + " |", "|---" * (len(methods) + 1) + "|"]
        for n in nt.network:
            L.append(f"| {n} | " + " | ".join(_cell(mt, n, m, key, fmt) for m in methods) + " |")
    L += ["", "## lagrangian_relabel: IPOPT time against the flat start", "",
          "Median IPOPT time (IPOPT's own wall time) of the final solve over the test loads and the paired "
          "flat start's on the same loads; speed-up = median over loads of t_flat / t_relabel.", "",
          "| network | local_frac | relabel (ms) | flat (ms) | speed-up vs flat | iterations relabel / flat | global rate |",
          "|---|---|---|---|---|---|---|"]
    for _, r in rt.iterrows():
        L.append(f"| {r.network} | {r.local_frac:g} | {_f(1e3 * _num(r, 'ipopt_time_median_s'), '{:.1f}')} | "
                 f"{_f(1e3 * _num(r, 'flat_ipopt_time_median_s'), '{:.1f}')} | {_f(r.speedup_vs_flat_median, '{:.2f}')} | "
                 f"{_f(r.ipopt_iter_median, '{:.0f}')} / {_f(r.flat_ipopt_iter_median, '{:.0f}')} | "
                 f"{_f(r.global_rate, '{:.2f}')} |" if r.status == "FINISHED" else
                 f"| {r.network} | {r.local_frac:g} | {r.status} | | | | |")
    L += ["", f"![global rates]({FIGURE}.png)", "", f"`{FIGURE}.png` / `.pdf`, data in `{FIGURE}.csv`.", "",
          f"## Where a method fails (global rate < {FAIL_GLOBAL_RATE}, convergence < {FAIL_CONVERGENCE_RATE}, "
          "or the run failed)", ""]
    L += [f"- {f}" for f in fails] or ["- none"]
    return "\n".join(L) + "\n"


def generate(cfg, argv: list[str] | None = None, runs: pd.DataFrame | None = None) -> Path:
    """Write ``ATLAS.md`` and the figure to ``cfg.report.out_dir`` (``cfg``: an
    :class:`acopfbench.app.schema.AtlasConfig`); returns ATLAS.md's path."""
    out = Path(cfg.report.out_dir)
    runs = ar.load_runs(cfg.tracking.uri, cfg.tracking.experiment, cfg.report.sweep) if runs is None else runs
    if not len(runs):
        raise ReportError("no atlas runs in the selection; run python -m acopfbench -m experiment=atlas")
    nt = network_table(runs, certify=cfg.certify)
    mt = method_table(runs)
    fig_global_rate(mt, list(nt.network), out)
    header = {"args": " ".join(argv or []), "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
              "uri": cfg.tracking.uri, "n_runs": len(runs),
              "sweeps": ", ".join(sorted({str(p)[:8] for p in runs.get("parent", pd.Series(dtype=str)).dropna()}))}
    text = markdown(nt, mt, relabel_table(runs), failures(runs), header)
    path = out / "ATLAS.md"
    if path.is_file() and KEEP_MARK in path.read_text():
        text += "\n" + KEEP_MARK + path.read_text().split(KEEP_MARK, 1)[1]
    path.write_text(text)
    nt.to_csv(out / "fig_atlas_networks.csv", index=False)
    mt.to_csv(out / "fig_atlas_methods.csv", index=False)
    log.info("atlas: %d networks, %d runs -> %s", len(nt), len(runs), path)
    return path
