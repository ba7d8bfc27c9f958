"""Regenerate the paper's figures and a results table from tracked runs.

    python -m acopfbench.report [tracking.uri=sqlite:///runs/mlflow.db] [report.out_dir=reports]
                                [report.sweep=<parent run id or name>]

Reads the FINISHED runs of the MLflow experiment (the latest per case, method and local_frac,
optionally only the children of one sweep) and writes, each as PNG and PDF with a CSV of the
plotted data:

* ``fig_22bus_cost_ratio``: cost ratio against the share of local solutions (Fig. 5);
* ``fig_39bus_ipopt_time``: IPOPT time per test instance, learned against random and flat (Fig. 6);
* ``fig_118bus_cost_ratio``: cost ratio against the share of local solutions (Fig. 7);
* ``fig_2bus_geometry``: L_rho (rho = 2) and L_mu at the local and the global multiplier over
  theta in [-pi, pi] (Fig. 2 of section IV), computed here, not read from runs;

and ``REPORT.md``: our numbers beside the paper's claims, per network.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

os.environ.setdefault("MPLBACKEND", "Agg")
import logging  # noqa: E402

logging.getLogger("matplotlib").setLevel(logging.WARNING)
log = logging.getLogger(__name__)

CASE_NAMES = {"22": "case22loop", "39": "case39", "118": "case118mod"}


# ---------------------------------------------------------------------------------------------
# reading runs
# ---------------------------------------------------------------------------------------------

def load_runs(uri: str, experiment: str, sweep: str | None = None) -> pd.DataFrame:
    """One row per FINISHED child run: params case/method/local_frac, all metrics, run id, dir."""
    from mlflow.tracking import MlflowClient
    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        raise SystemExit(f"no MLflow experiment {experiment!r} at {uri}; run some experiments first")
    runs = client.search_runs([exp.experiment_id], max_results=50000)
    parents = set()
    for want in [w.strip() for w in str(sweep).split(",")] if sweep else []:
        ids = {r.info.run_id for r in runs if r.info.run_id.startswith(want) or r.info.run_name == want}
        if not ids:
            raise SystemExit(f"no sweep run {want!r} in experiment {experiment!r}")
        parents |= ids
    rows = []
    for r in runs:
        if r.info.status != "FINISHED" or r.data.tags.get("acopfbench.kind") == "sweep":
            continue
        if parents and r.data.tags.get("mlflow.parentRunId") not in parents:
            continue
        p = r.data.params
        if "method" not in p:
            continue
        rows.append({"run_id": r.info.run_id, "start_time": r.info.start_time,
                     "case": _case_name(p.get("case", "")), "method": method_label(p),
                     "local_frac": float(p.get("local_frac", "nan")), "seed": p.get("seed"),
                     "n_samples": p.get("n_samples"), "artifact_uri": r.info.artifact_uri,
                     "run_dir": r.data.tags.get("run_dir"), **r.data.metrics})
    df = pd.DataFrame(rows)
    if len(df):
        df = df.sort_values("start_time").groupby(["case", "method", "local_frac"], as_index=False).last()
    return df


def method_label(params: dict) -> str:
    """Method name, with its Lagrangian variant when not the faithful one and '+dual' when the
    multipliers are passed too: e.g. ``lagrangian[diffbound]``, ``lagrangian_relabel+dual``."""
    m = params.get("method", "?")
    v = params.get("method.variant")
    if v not in (None, "None", "faithful") and m in ("lagrangian", "lagrangian_relabel", "iterative"):
        m = f"{m}[{v}]"
    if params.get("method.dual") == "True" and m.startswith("lagrangian_relabel"):
        m += "+dual"
    return m


def _case_name(c: str) -> str:
    c = str(c)
    return CASE_NAMES.get(c, Path(c).stem if c.endswith(".m") else c)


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


# ---------------------------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------------------------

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


def fig_cost_ratio(runs: pd.DataFrame, case: str, out: Path, title: str) -> list[str]:
    import matplotlib.pyplot as plt
    keep = runs.method.isin(["lagrangian", "baker2020", "regression"]) | runs.method.str.startswith("lagrangian[")
    sub = runs[(runs.case == case) & keep] if len(runs) else runs
    if not len(sub):
        return _no_runs(out, _fig_name(case), title, f"{case}: lagrangian / baker2020 runs")
    cols = ["method", "local_frac", "cost_ratio_mean", "cost_ratio_max", "global_rate", "pf_cost_ratio_mean",
            "max_violation", "n_test"]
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
        ax.plot(d.local_frac, d.cost_ratio_mean, st if len(d) > 1 else st[0], color=c, label=lab)
        if m != "baker2020" and "global_rate" in d:
            ax2.plot(d.local_frac, d.global_rate, st if len(d) > 1 else st[0], color=c, label=lab)
    d = data[data.method == "baker2020"]
    if len(d) and "pf_cost_ratio_mean" in d:
        ax.plot(d.local_frac, d.pf_cost_ratio_mean, "s--", color="C3", alpha=0.5,
                label="Baker 2020 after power flow (slack's real output)")
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    ax.set_ylabel("cost / global optimum\n(converged test loads)")
    ax.set_title(title)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    ax2.set_ylim(-0.05, 1.05)
    ax2.set_ylabel("share of test loads\nsolved to the global")
    ax2.set_xlabel("share of strictly local solutions in the training set")
    ax2.grid(alpha=0.3)
    return _save(fig, data, out, _fig_name(case))


def fig_39_time(runs: pd.DataFrame, uri: str, out: Path) -> list[str]:
    import matplotlib.pyplot as plt
    sub = runs[(runs.case == "case39") & runs.method.isin(["lagrangian", "lagrangian_relabel"])] if len(runs) else runs
    frames = []
    for _, r in sub.iterrows():
        df = instances(r, uri)
        if df is None:
            continue
        frames.append(pd.DataFrame({"instance": df.instance, "method": r.method, "time_s": df.time_s,
                                    "inference_time_s": df.inference_time_s, "random_time_s": df.random_time_s,
                                    "flat_time_s": df.flat_time_s, "iterations": df.iterations,
                                    "random_iterations": df.random_iterations,
                                    "flat_iterations": df.flat_iterations}))
    if not frames:
        return _no_runs(out, "fig_39bus_ipopt_time", "39-bus: IPOPT time per instance",
                        "case39: lagrangian / lagrangian_relabel runs")
    data = pd.concat(frames, ignore_index=True)
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    base = data[data.method == data.method.iloc[0]]
    ax.plot(base.instance, 1e3 * base.random_time_s, color="C3", lw=0.9, label="random Gaussian start")
    ax.plot(base.instance, 1e3 * base.flat_time_s, color="0.5", lw=0.9, label="flat start")
    for m, c in (("lagrangian", "C0"), ("lagrangian_relabel", "C2")):
        d = data[data.method == m]
        if len(d):
            ax.plot(d.instance, 1e3 * (d.time_s + d.inference_time_s), color=c, lw=0.9,
                    label={"lagrangian": "Algorithm 1 start", "lagrangian_relabel": "relabelled learned start"}[m])
    ax.set_xlabel("test instance")
    ax.set_ylabel("IPOPT time (+ inference) [ms]")
    ax.set_title("39-bus: IPOPT time per instance")
    ax.set_yscale("log")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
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


# ---------------------------------------------------------------------------------------------
# the report
# ---------------------------------------------------------------------------------------------

PAPER = {
    "case22loop": "local solution 30 % above the global; Algorithm 1 at the global cost for every local fraction; "
                  "baseline cost rises with the local fraction",
    "case39": "a single solution; learned start 12 % faster on average than a random Gaussian start",
    "case118mod": "three solutions, the worst 39 % above the global; Algorithm 1 global for local fractions "
                  "0.5, 0.75, 1; baseline above global and rising",
}


def _fmt(x, nd=4):
    try:
        x = float(x)
    except (TypeError, ValueError):
        return "-"
    return "-" if not np.isfinite(x) else f"{x:.{nd}f}"


def write_report(runs: pd.DataFrame, out: Path, figures: list[str], geometry: dict, notes: str = "") -> Path:
    lines = ["# acopfbench report", "",
             "Generated by `python -m acopfbench.report` from the tracked runs; every number below is read "
             "from a run's `metrics.json` as logged to MLflow.", ""]
    lines += ["## Our numbers beside the paper's", "",
              "| network | method | local frac | cost ratio mean | cost ratio max | global rate | convergence | "
              "speed-up vs random (mean) | iter ratio vs flat (median) | Baker after PF | max violation [p.u.] | n test |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    order = {"case22loop": 0, "case39": 1, "case118mod": 2}
    if len(runs):
        runs = runs.assign(_o=runs.case.map(order).fillna(9)).sort_values(["_o", "method", "local_frac"])
        for _, r in runs.iterrows():
            lines.append(f"| {r.case} | {r.method} | {r.local_frac:.2f} | {_fmt(r.get('cost_ratio_mean'))} | "
                         f"{_fmt(r.get('cost_ratio_max'))} | {_fmt(r.get('global_rate'), 3)} | "
                         f"{_fmt(r.get('convergence_rate'), 3)} | {_fmt(r.get('speedup_vs_random_mean'), 3)} | "
                         f"{_fmt(r.get('iter_ratio_vs_flat_median'), 2)} | {_fmt(r.get('pf_cost_ratio_mean'))} | "
                         f"{_fmt(r.get('max_violation'), 3)} | {int(r.get('n_test', 0) or 0)} |")
    lines += ["", "## The paper's claims", ""]
    for k, v in PAPER.items():
        lines.append(f"- **{k}**: {v}")
    lines += ["", "## 2-bus geometry (section IV)", "",
              f"Parameters {json.dumps(geometry['params'])}: global theta = {geometry['theta_global']:.4f}, "
              f"strict local theta = {geometry['theta_local']:.4f}; argmin of L_mu at the local multiplier = "
              f"{geometry['argmin_L_mu_local']:.4f}, at the global multiplier = {geometry['argmin_L_mu_global']:.4f}.",
              "", "## Figures", ""]
    for f in figures:
        if f.endswith(".png"):
            lines.append(f"![{f}]({f})")
    if notes:
        lines += ["", notes]
    p = out / "REPORT.md"
    p.write_text("\n".join(lines) + "\n")
    return p


def sweep_parents(uri: str, experiment: str, sweep: str | None) -> list[str]:
    """The parent run ids that ``sweep`` (ids, id prefixes or run names, comma-separated) names."""
    if not sweep:
        return []
    from mlflow.tracking import MlflowClient
    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        return []
    runs = client.search_runs([exp.experiment_id], "tags.`acopfbench.kind` = 'sweep'", max_results=50000)
    wants = [w.strip() for w in str(sweep).split(",")]
    return [r.info.run_id for r in runs if any(r.info.run_id.startswith(w) or r.info.run_name == w for w in wants)]


def log_to_sweeps(uri: str, experiment: str, sweep: str | None, out: Path) -> list[str]:
    """Log the report's figures, tables and REPORT.md to the parent run of each sweep it covers
    (artifact folder ``report/``); returns those run ids."""
    from .tracking import Tracker
    ids = sweep_parents(uri, experiment, sweep)
    for rid in ids:
        t = Tracker(True, uri, experiment)
        t.run_id = rid
        t.log_artifacts_to(out, "report")
    if ids:
        log.info("report logged to the sweep parent run(s) %s", ", ".join(ids))
    return ids


def generate(uri: str, experiment: str, out_dir: str | Path, sweep: str | None = None,
             log_to_parent: bool = True) -> dict:
    """Figures, CSVs and REPORT.md in ``out_dir`` from the tracked runs (only those of ``sweep``
    when given; the report is then also logged to the sweep's parent run)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs = load_runs(uri, experiment, sweep)
    figures = []
    figures += fig_cost_ratio(runs, "case22loop", out, "22-bus: cost against training-set quality")
    figures += fig_39_time(runs, uri, out)
    figures += fig_cost_ratio(runs, "case118mod", out, "118-bus: cost against training-set quality")
    gfiles, geometry = fig_2bus(out)
    figures += gfiles
    if len(runs):
        runs.drop(columns=["artifact_uri"], errors="ignore").to_csv(out / "runs.csv", index=False)
    notes_file = out / "NOTES.md"
    notes = notes_file.read_text() if notes_file.exists() else ""
    rep = write_report(runs, out, figures, geometry, notes)
    logged = log_to_sweeps(uri, experiment, sweep, out) if log_to_parent else []
    log.info("report: %d runs -> %s", len(runs), rep)
    return {"runs": int(len(runs)), "figures": [f for f in figures if f.endswith(".png")], "report": str(rep),
            "logged_to": logged}


def main() -> None:
    import hydra
    from omegaconf import DictConfig

    from .config import register
    register()

    from .cli import CONFIG_PATH

    @hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="report")
    def _main(cfg: DictConfig):
        res = generate(cfg.tracking.uri, cfg.report.experiment, cfg.report.out_dir, cfg.report.sweep)
        print(f"[acopfbench.report] {res['runs']} runs -> {res['report']} ({len(res['figures'])} figures)")

    from .cli import run_entry
    run_entry(_main, "acopfbench-report")


if __name__ == "__main__":
    sys.exit(main())
