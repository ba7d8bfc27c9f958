"""Regenerate the paper's figures and a results table from tracked runs.

    python -m acopfbench.report [tracking.uri=sqlite:///runs/mlflow.db] [report.out_dir=reports]
                                [report.sweep=<parent run id or name>[,<another>]] [report.n_boot=1000]

Reads the FINISHED runs of the MLflow experiment (the latest per case, method, local_frac and seed,
optionally only the children of the sweeps named), aggregates each point over its seeds (mean and
a 95 % bootstrap interval over seeds and test loads: :mod:`acopfbench.reporting.intervals`) and writes the
paper's figures (:mod:`acopfbench.reporting.paper_figures`: ``fig_22bus_cost_ratio``, ``fig_39bus_ipopt_time``,
``fig_118bus_cost_ratio``, ``fig_2bus_geometry``, each as PNG and PDF with a CSV of the plotted
data), ``runs.csv`` (one row per run), ``points.csv`` (one row per point, with intervals) and
``REPORT.md``, whose sections are :data:`SECTIONS`: the table, the paper's claims with their
intervals (:mod:`acopfbench.reporting.claims`), the geometry, the figures, ``NOTES.md``.  Bundled case
aliases (``22``) are named as the registry (:data:`acopfbench.grid.cases.ALIASES`) names them.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from acopfbench.reporting.run_reader import latest, open_experiment, point_key, search_runs, sweep_ids
from acopfbench.grid.cases import ALIASES
from acopfbench.reporting.paper_figures import fig_2bus, fig_39_time, fig_cost_ratio, instances
from acopfbench.reporting.intervals import aggregate, check_report_settings, fmt

log = logging.getLogger(__name__)

# ---------------------------------------------------------------------------------------------
# reading runs
# ---------------------------------------------------------------------------------------------

def load_runs(uri: str, experiment: str, sweep: str | None = None) -> pd.DataFrame:
    """One row per FINISHED child run, the latest per case, method, local_frac and seed: params
    case/method/local_frac/seed, the method's package and version (a plugin's, or acopfbench's),
    the job's command-line overrides (where logged), the load sampler (:func:`sampler_of`), all
    metrics, run id, dir."""
    jobs = job_runs(uri, experiment, sweep)
    if not len(jobs):
        return jobs
    keys = ["case", "method", "local_frac", "seed"]
    df = latest(jobs[jobs.status == "FINISHED"].drop(columns="status").to_dict("records"), keys)
    return df.sort_values(keys).reset_index(drop=True) if len(df) else df


def job_runs(uri: str, experiment: str, sweep: str | None = None) -> pd.DataFrame:
    """One row per job run of ``experiment`` (only the children of ``sweep`` when given), whatever
    its MLflow status (``status``: FINISHED, FAILED, KILLED, RUNNING, ...), with the columns of
    :func:`load_runs`.  A FINISHED run without a ``method`` param (logged when a job ends) and any
    run without its config's params (a job that failed before logging them) is left out: it names
    no cell.  The leaderboard reads this to mark the cells whose runs failed."""
    client, exp_id = open_experiment(uri, experiment, "run some experiments first")
    runs = search_runs(client, uri, exp_id)
    parents = set(sweep_ids(runs, sweep, f"experiment {experiment!r}"))
    rows = []
    for r in runs:
        if r.data.tags.get("acopfbench.kind") == "sweep":
            continue
        if parents and r.data.tags.get("mlflow.parentRunId") not in parents:
            continue
        p = r.data.params
        if "method" not in p and (r.info.status == "FINISHED" or "method.name" not in p or "case" not in p):
            continue
        rows.append({"run_id": r.info.run_id, "start_time": r.info.start_time, "status": r.info.status,
                     "case": _case_name(p.get("case", "")), "method": method_label(p),
                     "local_frac": float(p.get("local_frac", "nan")), "seed": _seed(p.get("seed")),
                     "sampler": sampler_of(p),
                     "n_samples": p.get("n_samples"), "output_map": p.get("method.output_map"),
                     "package": p.get("method_package", "acopfbench"),
                     "package_version": p.get("method_package_version", p.get("package_version")),
                     "overrides": r.data.tags.get("acopfbench.overrides"),
                     "point_key": point_key(p),
                     "artifact_uri": r.info.artifact_uri,
                     "run_dir": r.data.tags.get("run_dir"), **r.data.metrics})
    return pd.DataFrame(rows)


def sampler_of(params: dict) -> str:
    """The load sampler a run's dataset was drawn with: the ``sampler`` param a finished run logs
    from its context, else its config's ``data.sampler.name``; a run logged before samplers existed
    drew with the paper's, ``uniform_per_bus``."""
    s = params.get("sampler", params.get("data.sampler.name"))
    return str(s) if s not in (None, "", "None") else "uniform_per_bus"


def _seed(s) -> int:
    """A run's seed param as an int (runs logged before the seed was a param: 0, the default)."""
    try:
        return int(s)
    except (TypeError, ValueError):
        return 0


def method_label(params: dict) -> str:
    """Method name, with its Lagrangian variant when not the faithful one and '+dual' when the
    multipliers are passed too: e.g. ``lagrangian[diffbound]``, ``lagrangian_relabel+dual``."""
    m = params.get("method", params.get("method.name", "?"))
    v = params.get("method.variant")
    if v not in (None, "None", "faithful") and m in ("lagrangian", "lagrangian_relabel", "iterative"):
        m = f"{m}[{v}]"
    if params.get("method.dual") == "True" and m.startswith("lagrangian_relabel"):
        m += "+dual"
    return m


def _case_name(c: str) -> str:
    c = str(c)
    return ALIASES.get(c, Path(c).stem if c.endswith(".m") else c)


# ---------------------------------------------------------------------------------------------
# the report: a list of sections
# ---------------------------------------------------------------------------------------------

PAPER = {
    "case22loop": "local solution 30 % above the global; Algorithm 1 at the global cost for every local fraction; "
                  "baseline cost rises with the local fraction",
    "case39": "a single solution; learned start 12 % faster on average than a random Gaussian start",
    "case118mod": "three solutions, the worst 39 % above the global; Algorithm 1 global for local fractions "
                  "0.5, 0.75, 1; baseline above global and rising",
}

#: the table's columns: (header, metric, decimals)
TABLE = [("cost ratio mean", "cost_ratio_mean", 4), ("cost ratio max", "cost_ratio_max", 4),
         ("global rate", "global_rate", 3), ("convergence", "convergence_rate", 3),
         ("speed-up vs random (mean)", "speedup_vs_random_mean", 3),
         ("iter ratio vs flat (median)", "iter_ratio_vs_flat_median", 2), ("Baker after PF", "pf_cost_ratio_mean", 4),
         ("max violation [p.u.]", "max_violation", 3)]

ORDER = {"case22loop": 0, "case39": 1, "case118mod": 2}


@dataclass
class ReportContext:
    """What a section of REPORT.md reads: the runs (one row per run), the points (one row per
    case, method and local_frac, aggregated over seeds: :func:`acopfbench.reporting.intervals.aggregate`), the
    figures written, the 2-bus geometry, the tracking URI and the output folder."""

    runs: pd.DataFrame
    points: pd.DataFrame
    out: Path
    uri: str = ""
    figures: list[str] = field(default_factory=list)
    geometry: dict = field(default_factory=dict)
    notes: str = ""
    level: float = 0.95


def _sorted_points(pts: pd.DataFrame) -> pd.DataFrame:
    if not len(pts):
        return pts
    return pts.assign(_o=pts.case.map(ORDER).fillna(9)).sort_values(["_o", "case", "method", "local_frac"])


def section_header(ctx: ReportContext) -> list[str]:
    seeds = sorted({str(s) for s in ctx.runs.get("seed", pd.Series(dtype=object)).dropna()}) if len(ctx.runs) else []
    many = len(ctx.points) and int(ctx.points.n_seeds.max()) > 1
    lines = ["# acopfbench report", "",
             "Generated by `python -m acopfbench.report` from the tracked runs; every number below is read "
             "from a run's `metrics.json` as logged to MLflow, or recomputed from its per-test-load results "
             "(`instances.parquet`).", ""]
    lines.append(f"{len(ctx.runs)} runs, {len(ctx.points)} points (case, method, local fraction), seeds "
                 f"{', '.join(seeds) or '-'}.")
    if many:
        lines.append(f"Each number is the mean over a point's seeds, with its {ctx.level:.0%} interval in brackets: "
                     "a two-stage percentile bootstrap over seeds and, within each seed, its test loads "
                     "(`acopfbench/reporting/intervals.py`); `seeds` gives how many seeds each point holds. A point with one "
                     "seed has no interval (its number alone, as that run logged it).")
    else:
        lines.append("One seed per point: the numbers are those of the runs, without intervals (a sweep over "
                     "`seed=0,1,2,3,4` gives each its interval over seeds and test loads).")
    return lines + [""]


def section_table(ctx: ReportContext) -> list[str]:
    lines = ["## Our numbers beside the paper's", "",
             "| network | method | local frac | " + " | ".join(h for h, _, _ in TABLE) + " | n test | seeds |",
             "|---|---|---|" + "---|" * len(TABLE) + "---|---|"]
    for _, r in _sorted_points(ctx.points).iterrows():
        cells = [fmt(r, m, nd) for _, m, nd in TABLE]
        lines.append(f"| {r.case} | {r.method} | {r.local_frac:.2f} | " + " | ".join(cells) +
                     f" | {int(r.get('n_test', 0) or 0)} | {int(r.n_seeds)} |")
    return lines + [""] + _mapping_note(ctx.runs)


def _mapping_note(runs: pd.DataFrame) -> list[str]:
    """Which output mapping produced the baker2020 numbers (``method.output_map`` of its runs)."""
    if not len(runs) or "output_map" not in runs:
        return []
    b = runs[runs.method.str.startswith("baker2020")]
    if not len(b):
        return []
    counts = b.output_map.fillna("not logged").astype(str).value_counts()
    return ["baker2020's output mapping (`method.output_map`): " + ", ".join(f"{k} in {v} runs" for k, v in counts.items())
            + " (`bounds`: the paper's sigmoid onto the variables' bounds; `labels`: onto the bounds "
              "intersected with the training labels' range widened by a margin).", ""]


def section_claims(ctx: ReportContext) -> list[str]:
    from acopfbench.reporting.claims import claims_section
    return claims_section(ctx.points, ctx.level)


def section_paper(ctx: ReportContext) -> list[str]:
    return ["## The paper's claims", ""] + [f"- **{k}**: {v}" for k, v in PAPER.items()] + [""]


def section_geometry(ctx: ReportContext) -> list[str]:
    g = ctx.geometry
    if not g:
        return []
    return ["## 2-bus geometry (section IV)", "",
            f"Parameters {json.dumps(g['params'])}: global theta = {g['theta_global']:.4f}, "
            f"strict local theta = {g['theta_local']:.4f}; argmin of L_mu at the local multiplier = "
            f"{g['argmin_L_mu_local']:.4f}, at the global multiplier = {g['argmin_L_mu_global']:.4f} "
            "(computed, not learned: no seed, no interval).", ""]


def section_figures(ctx: ReportContext) -> list[str]:
    lines = ["## Figures", ""]
    if len(ctx.points) and int(ctx.points.n_seeds.max()) > 1:
        lines += [f"Error bars: the {ctx.level:.0%} intervals of the table (over seeds and test loads).", ""]
    return lines + [f"![{f}]({f})" for f in ctx.figures if f.endswith(".png")] + [""]


def section_notes(ctx: ReportContext) -> list[str]:
    return [ctx.notes] if ctx.notes else []


#: REPORT.md's sections in order, each ``f(ReportContext) -> list of Markdown lines``; another
#: section (e.g. an atlas) is added by inserting its function here or passing ``sections=``.
SECTIONS: list[Callable[[ReportContext], list[str]]] = [section_header, section_table, section_claims,
                                                         section_paper, section_geometry, section_figures,
                                                         section_notes]


def write_report(ctx: ReportContext, sections: list | None = None) -> Path:
    lines: list[str] = []
    for sec in sections if sections is not None else SECTIONS:
        lines += sec(ctx)
    p = ctx.out / "REPORT.md"
    p.write_text("\n".join(lines).rstrip("\n") + "\n")
    return p


def sweep_parents(uri: str, experiment: str, sweep: str | None) -> list[str]:
    """The parent run ids that ``sweep`` (ids, id prefixes or run names, comma-separated) names."""
    if not sweep:
        return []
    client, exp_id = open_experiment(uri, experiment, "run some experiments first")
    runs = search_runs(client, uri, exp_id, "tags.`acopfbench.kind` = 'sweep'")
    wants = [w.strip() for w in str(sweep).split(",")]
    return [r.info.run_id for r in runs if any(r.info.run_id.startswith(w) or r.info.run_name == w for w in wants)]


def log_to_sweeps(uri: str, experiment: str, sweep: str | None, out: Path) -> list[str]:
    """Log the report's figures, tables and REPORT.md to the parent run of each sweep it covers
    (artifact folder ``report/``); returns those run ids.  Only artifacts are added (files in the
    runs' artifact store): the store's database is not written to.  A failure is a warning: the
    report is written already."""
    from mlflow.tracking import MlflowClient
    ids = sweep_parents(uri, experiment, sweep)
    client = MlflowClient(tracking_uri=uri)
    logged = []
    for rid in ids:
        try:
            client.log_artifacts(rid, str(out), "report")
            logged.append(rid)
        except Exception as exc:  # noqa: BLE001 - an artifact store that refuses: the report stands
            log.warning("could not log the report to the sweep parent run %s: %s: %s", rid, type(exc).__name__,
                        (str(exc).splitlines() or [""])[0][:200])
    if logged:
        log.info("report logged to the sweep parent run(s) %s", ", ".join(logged))
    return logged


def generate(uri: str, experiment: str, out_dir: str | Path, sweep: str | None = None,
             log_to_parent: bool = True, n_boot: int = 1000, level: float = 0.95, boot_seed: int = 0,
             sections: list | None = None) -> dict:
    """Figures, CSVs and REPORT.md in ``out_dir`` from the tracked runs (only those of ``sweep``
    when given; the report is then also logged to the sweep's parent run).  ``n_boot``, ``level``
    and ``boot_seed``: the intervals' bootstrap (:func:`acopfbench.reporting.intervals.aggregate`);
    ``sections``: REPORT.md's sections (default :data:`SECTIONS`)."""
    check_report_settings(n_boot, level, boot_seed)
    out = Path(out_dir)
    runs = load_runs(uri, experiment, sweep)  # first: a store that cannot be read leaves no folder behind
    out.mkdir(parents=True, exist_ok=True)
    points = aggregate(runs, lambda r: instances(r, uri), n_boot=n_boot, seed=boot_seed, level=level)
    figures = []
    figures += fig_cost_ratio(points, "case22loop", out, "22-bus: cost against training-set quality")
    figures += fig_39_time(runs, uri, out, n_boot=n_boot, level=level, seed=boot_seed)
    figures += fig_cost_ratio(points, "case118mod", out, "118-bus: cost against training-set quality")
    gfiles, geometry = fig_2bus(out)
    figures += gfiles
    if len(runs):
        runs.drop(columns=["artifact_uri"], errors="ignore").to_csv(out / "runs.csv", index=False)
        _sorted_points(points).drop(columns=["_o"], errors="ignore").to_csv(out / "points.csv", index=False)
    notes_file = out / "NOTES.md"
    notes = notes_file.read_text() if notes_file.exists() else ""
    ctx = ReportContext(runs=runs, points=points, out=out, uri=uri, figures=figures, geometry=geometry,
                        notes=notes, level=level)
    rep = write_report(ctx, sections)
    logged = log_to_sweeps(uri, experiment, sweep, out) if log_to_parent else []
    n_seeds = {int(k): int(v) for k, v in points.n_seeds.value_counts().items()} if len(points) else {}
    log.info("report: %d runs, %d points (seeds per point: %s) -> %s", len(runs), len(points), n_seeds, rep)
    return {"runs": int(len(runs)), "points": int(len(points)), "seeds_per_point": n_seeds,
            "figures": [f for f in figures if f.endswith(".png")], "report": str(rep), "logged_to": logged}


def generate_leaderboard(uri: str, experiment: str, out_dir: str | Path, command: str, sweep: str | None = None,
                         n_boot: int = 1000, level: float = 0.95, boot_seed: int = 0, min_seeds: int = 5) -> dict:
    """``LEADERBOARD.md``, ``leaderboard.csv`` and ``fig_leaderboard`` (the paper's regime only) in
    ``out_dir`` from the tracked runs of every status (:func:`job_runs`: the numbers from the
    FINISHED ones, the others mark their cells; :mod:`acopfbench.reporting.leaderboard`);
    ``command`` is the one written at its top (the command that regenerates it)."""
    from acopfbench.reporting import leaderboard
    from acopfbench.reporting.leaderboard_figure import fig_leaderboard
    out = Path(out_dir)
    jobs = job_runs(uri, experiment, sweep)
    lb = leaderboard.build(jobs, lambda r: instances(r, uri), command, n_boot=n_boot, seed=boot_seed, level=level,
                           min_seeds=min_seeds)
    paper = leaderboard.paper_view(lb)
    figs = fig_leaderboard(paper, out) if len(paper.points) else []
    files = leaderboard.write(lb, out, figs)
    gaps = leaderboard.n_missing(lb)
    log.info("leaderboard: %d runs, %d cells, %d missing -> %s", lb.n_read, len(lb.points), gaps,
             out / "LEADERBOARD.md")
    return {"runs": int(lb.n_read), "cells": int(len(lb.points)), "missing": int(gaps),
            "report": str(out / "LEADERBOARD.md"), "files": files}
