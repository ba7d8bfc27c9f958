"""``LEADERBOARD.md``: every method on every network, from tracked runs only.

One table per local fraction: one row per method (a plugin's named with its package and version),
one column group per network: global rate, mean cost ratio, median IPOPT iterations, and the
median iteration and time ratios against the flat start on the same test loads (``> 1``: fewer
iterations / less time than flat).  Each cell is the mean over the point's seeds with its 95 %
interval (:func:`acopfbench.reporting.intervals.aggregate`: bootstrap over seeds and test loads);
a cell with fewer than ``min_seeds`` seeds is marked and listed under "Missing".  The commands that
reproduce each cell (the jobs' own overrides, the seeds joined) close the file.
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from acopfbench.reporting.intervals import aggregate, fmt

#: a network's column group: (header, metric, decimals)
COLUMNS = [("global rate", "global_rate", 3), ("cost ratio", "cost_ratio_mean", 4),
           ("IPOPT iter. (median)", "ipopt_iter_median", 1), ("iter. vs flat", "iter_ratio_vs_flat_median", 2),
           ("time vs flat", "speedup_vs_flat_median", 2)]
METRICS = [m for _, m, _ in COLUMNS]
NETWORK_ORDER = {"case22loop": 0, "case39": 1, "case118mod": 2}
#: overrides that do not change a run's results (where it logs, caches, how many processes), left
#: out of the reproducing command
NOT_RESULTS = ("tracking.", "hydra.", "parallel.", "data.cache_dir", "progress", "seed")


@dataclass
class Leaderboard:
    """The leaderboard's cells (:func:`acopfbench.reporting.intervals.aggregate` rows, one per
    network, method and local fraction), its runs and what reproduces it."""

    points: pd.DataFrame
    runs: pd.DataFrame
    command: str
    min_seeds: int = 5
    level: float = 0.95
    methods: list[str] = field(default_factory=list)
    networks: list[str] = field(default_factory=list)
    left_out: list[str] = field(default_factory=list)  # cells whose runs of an older configuration were left out


def method_names(runs: pd.DataFrame) -> dict[str, str]:
    """Method -> its row label: a plugin's method with ``(package version)``."""
    out = {}
    for m, grp in runs.groupby("method"):
        pk = grp.get("package", pd.Series(["acopfbench"] * len(grp))).fillna("acopfbench")
        vers = sorted({f"{p} {v}" for p, v in zip(pk, grp.get("package_version", pk)) if p != "acopfbench"})
        out[m] = f"{m} ({', '.join(vers)})" if vers else m
    return out


def build(runs: pd.DataFrame, load_instances, command: str, n_boot: int = 1000, seed: int = 0,
          level: float = 0.95, min_seeds: int = 5) -> Leaderboard:
    """The leaderboard of ``runs`` (:func:`acopfbench.reporting.paper_report.load_runs`), each cell
    from the runs of one configuration (:func:`one_configuration`)."""
    runs, left_out = one_configuration(runs)
    points = aggregate(runs, load_instances, metrics=METRICS, n_boot=n_boot, seed=seed, level=level) \
        if len(runs) else pd.DataFrame()
    nets = sorted(set(runs.case), key=lambda c: (NETWORK_ORDER.get(c, 9), c)) if len(runs) else []
    methods = _method_order(runs)
    return Leaderboard(points, runs, command, min_seeds, level, methods, nets, left_out)


def one_configuration(runs: pd.DataFrame) -> tuple[pd.DataFrame, list[str]]:
    """Per cell (network, method, local fraction), only the runs of the configuration of its latest
    run (``point_key``: the logged settings without the seed,
    :func:`acopfbench.reporting.run_reader.point_key`), so a cell never mixes seeds run with
    different settings (a changed default); the cells that lost runs, as lines."""
    if not len(runs) or "point_key" not in runs:
        return runs, []
    keep, notes = [], []
    for (case, method, lf), grp in runs.groupby(["case", "method", "local_frac"], sort=True):
        same = grp[grp.point_key == grp.sort_values("start_time").point_key.iloc[-1]]
        gone = grp[~grp.index.isin(same.index)]
        if len(gone):
            notes.append(f"{case} x {method} (local_frac {lf:.2f}): {len(gone)} run(s) of an earlier configuration "
                         f"left out (seeds {','.join(str(s) for s in sorted(gone.seed))}, not rerun with the latest)")
        keep.append(same)
    return pd.concat(keep, ignore_index=True), notes


def _method_order(runs: pd.DataFrame) -> list[str]:
    """Baselines first (flat, then by name), then the others by name."""
    if not len(runs):
        return []
    ms = sorted(set(runs.method))
    return [m for m in ("flat",) if m in ms] + [m for m in ms if m != "flat"]


def _cell(pt: pd.Series | None, metric: str, nd: int, min_seeds: int) -> str:
    if pt is None:
        return "-"
    s = fmt(pt, metric, nd)
    k = int(pt.n_seeds)
    return s if k >= min_seeds or s == "-" else f"{s} ({k} seed{'s' * (k > 1)})"


def table(lb: Leaderboard, local_frac: float) -> list[str]:
    """The table of one local fraction: a row per method, a column group per network."""
    pts = lb.points[lb.points.local_frac == local_frac] if len(lb.points) else lb.points
    by = {(r.case, r.method): r for _, r in pts.iterrows()}
    labels = method_names(lb.runs)
    head = "| method | " + " | ".join(f"{net}: {h}" for net in lb.networks for h, _, _ in COLUMNS) + " |"
    lines = [head, "|---|" + "---|" * (len(COLUMNS) * len(lb.networks))]
    for m in lb.methods:
        if not any((n, m) in by for n in lb.networks):
            continue
        cells = [_cell(by.get((n, m)), metric, nd, lb.min_seeds) for n in lb.networks for _, metric, nd in COLUMNS]
        lines.append(f"| {labels.get(m, m)} | " + " | ".join(cells) + " |")
    return lines


def missing(lb: Leaderboard, local_frac: float) -> list[str]:
    """The cells (network x method, every method and network of the leaderboard) with fewer than
    ``min_seeds`` finished seeds, with the seeds they have."""
    pts = lb.points[lb.points.local_frac == local_frac] if len(lb.points) else lb.points
    by = {(r.case, r.method): r for _, r in pts.iterrows()}
    out = []
    for n in lb.networks:
        for m in lb.methods:
            r = by.get((n, m))
            if r is None:
                out.append(f"{n} x {m}: no finished run")
            elif int(r.n_seeds) < lb.min_seeds:
                out.append(f"{n} x {m}: {int(r.n_seeds)} of {lb.min_seeds} seeds (seeds {r.seeds})")
    return out


def cell_command(runs: pd.DataFrame) -> str:
    """The command that reproduces one cell: its jobs' overrides (those that change results; the
    same for every seed), the seeds joined into one sweep."""
    seeds = sorted({int(s) for s in runs.seed})
    ovs = [o for o in runs.get("overrides", pd.Series(dtype=object)).dropna()]
    if ovs:
        kept = [o for o in shlex.split(str(ovs[0])) if not o.lstrip("+~").startswith(NOT_RESULTS)]
    else:  # a run logged before its overrides were: rebuilt from its params
        r = runs.iloc[0]
        kept = [f"method={r.method}", f"case={r.case}", f"local_frac={r.local_frac}"]
        kept += [f"data.n_samples={r.n_samples}"] if r.get("n_samples") else []
    kept = [o.replace("\\:", ":") for o in kept]
    return "acopfbench -m " + " ".join(shlex.quote(o) for o in kept) + f" seed={','.join(map(str, seeds))}"


def commands(lb: Leaderboard) -> list[str]:
    lines = ["| network | local frac | method | seeds | command |", "|---|---|---|---|---|"]
    for (n, lf, m), grp in lb.runs.groupby(["case", "local_frac", "method"]):
        lines.append(f"| {n} | {lf:.2f} | {m} | {len(grp)} | `{cell_command(grp)}` |")
    return lines


def render(lb: Leaderboard, figure: str | None = None) -> str:
    """LEADERBOARD.md's text."""
    lines = ["# Leaderboard", "", f"Regenerate: `{lb.command}`", "",
             f"From the FINISHED tracked runs only ({len(lb.runs)} runs; the latest per network, method, local "
             f"fraction and seed). Each cell: the mean over the seeds, with its {lb.level:.0%} interval in brackets "
             "(two-stage bootstrap over seeds and test loads, `acopfbench/reporting/intervals.py`); a cell with "
             f"fewer than {lb.min_seeds} seeds says how many it has. Global rate: share of test loads solved to "
             "the labelled global optimum (1e-4); cost ratio: final cost / global cost over the converged loads; "
             "IPOPT iter.: median iterations of the final solve; iter. / time vs flat: median over test loads of "
             "the flat start's iterations (time) over the method's (time with its inference), both solved with the "
             "same IPOPT options (> 1: the method is faster). baker2020's final step is a power flow, not IPOPT "
             "(its cost ratio is that of its predicted dispatch, its IPOPT columns are empty).", ""]
    for lf in sorted(set(lb.points.local_frac)) if len(lb.points) else []:
        lines += [f"## local_frac = {lf:.2f}", ""] + table(lb, lf) + [""]
        gone = missing(lb, lf)
        lines += ["Missing (fewer than the seeds asked for):", ""] + [f"- {g}" for g in gone] + [""] if gone else \
            ["No cell is missing.", ""]
    if lb.left_out:
        lines += ["Left out (each cell is one configuration, that of its latest run):", ""] + \
            [f"- {n}" for n in lb.left_out] + [""]
    if figure:
        lines += [f"![leaderboard]({figure})", ""]
    lines += ["## Commands", "", "Each cell's jobs, with the overrides that change results (tracking, cache, "
              "process and sweep-folder settings left out) and its seeds as one sweep:", ""] + commands(lb)
    return "\n".join(lines).rstrip("\n") + "\n"


def write(lb: Leaderboard, out: Path, figure_files: list[str]) -> list[str]:
    """``LEADERBOARD.md`` (showing the figure, the first PNG of ``figure_files``) and
    ``leaderboard.csv`` in ``out``; the files written, the figure's included."""
    out.mkdir(parents=True, exist_ok=True)
    png = next((f for f in figure_files if f.endswith(".png")), None)
    (out / "LEADERBOARD.md").write_text(render(lb, png))
    files = ["LEADERBOARD.md", *figure_files]
    if len(lb.points):
        cols = ["case", "method", "local_frac", "n_seeds", "seeds", "n_test"] + \
            [c for m in METRICS for c in (m, f"{m}_lo", f"{m}_hi") if c in lb.points]
        lb.points[[c for c in cols if c in lb.points]].to_csv(out / "leaderboard.csv", index=False)
        files.append("leaderboard.csv")
    return files


def finite(x) -> bool:
    try:
        return bool(np.isfinite(float(x)))
    except (TypeError, ValueError):
        return False
