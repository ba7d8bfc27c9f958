"""``REGIME_MAP.md``: where in load space a network has several optima, and which methods still
reach its global optimum there.

Per network (a case under one load sampler: ``case118mod (glocal)`` and ``case118mod (profile)``
are two), over the latest FINISHED tracked run per method, local fraction and seed whose
per-test-load table (``instances.parquet``) has ``load_factor`` (the test load's total over the
nominal total, written by :func:`acopfbench.bench.harness.evaluate`; a run tracked before it was
recorded is left out and listed), the network's test loads are cut into ``bins`` equal-width bins
over their observed load-factor range (the last bin closed).  Per bin:

* **n loads**: the network's distinct test loads in the bin (a load two runs share, the same
  sample at the same load factor, counted once).
* **2+ optima share**: among those loads with a known ``n_optima`` (``-1`` is unknown), the share
  with at least two distinct optima labelled, with a **Wilson score interval** over those loads:
  the labels are a property of the loads, the same for every seed, so the loads are pooled over
  the network's runs.
* **global rate** of each method at each local fraction: the share of the bin's test loads whose
  final step reached the labelled global, by the definition of
  :data:`acopfbench.reporting.intervals.STATS` (``global_rate``: converged with cost within
  :data:`~acopfbench.core.tolerances.GLOBAL_RTOL`, 1e-4, of ``f_global``; Baker's predicted cost
  within it), averaged over the seeds with loads in the bin.  Its interval is the two-stage
  percentile **bootstrap over seeds and, per seed, its loads in the bin**
  (:func:`acopfbench.reporting.intervals.interval`, as every other interval of the reports) where
  the bin holds two seeds or more, and a **Wilson interval over the loads** of the one seed where
  it holds one (marked ``*``: it leaves out the spread between seeds).

A method's seeds come from one configuration, that of its latest run, as the leaderboard's cells
(:func:`acopfbench.reporting.leaderboard.one_configuration`).  The figure is
:mod:`acopfbench.reporting.regime_map_figure`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from statistics import NormalDist

import numpy as np
import pandas as pd

from acopfbench.core import checks
from acopfbench.reporting.intervals import STATS, check_report_settings, interval, kind_of, load_pool
from acopfbench.reporting.leaderboard import NETWORK_ORDER, method_names, one_configuration
from acopfbench.reporting.run_reader import latest

#: the series of a bin that is no method's: the share of its loads with two optima or more
SHARE = "2+ optima"
#: the load sampler of a run that records none (one from before samplers): the paper's
PAPER_SAMPLER = "uniform_per_bus"
#: what to run when no run has a load factor (the wide regimes sample loads far from nominal)
NO_RUNS = ("no FINISHED tracked run has a load_factor in its per-test-load results (runs tracked before it was "
           "recorded are left out): run `acopfbench -m experiment=wide seed=0,1,2,3,4` (or any acopfbench run), "
           "then report again")
#: regime_map.csv's columns: one row per network, bin and series (the share, or a method at a local fraction)
COLUMNS = ["network", "case", "sampler", "bin", "lf_lo", "lf_hi", "series", "method", "local_frac", "n_loads",
           "n_known", "n_seeds", "value", "lo", "hi", "interval"]
BOOT = "bootstrap over seeds x loads"
WILSON_LOADS = "Wilson over loads"
WILSON_ONE_SEED = "Wilson over loads (1 seed)"


@dataclass
class RegimeMap:
    """The map's rows (:data:`COLUMNS`), the runs mapped, the runs left out for want of a load
    factor, and what regenerates it.  A *network* is a case under one load sampler
    (``case118mod (glocal)``): the same grid under another sampler is another map."""

    rows: pd.DataFrame
    runs: pd.DataFrame
    command: str
    n_bins: int = 8
    level: float = 0.95
    networks: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)  # runs without load_factor, as lines
    n_skipped: int = 0  # how many runs they are
    left_out: list[str] = field(default_factory=list)  # runs of an earlier configuration, as lines
    labels: dict[str, str] = field(default_factory=dict)  # method -> its label (a plugin with its package)

    def share(self, net: str) -> pd.DataFrame:
        """A network's 2+ optima share, one row per bin (every bin, empty ones included)."""
        d = self.rows
        return d[(d.network == net) & (d.series == SHARE)].sort_values("bin")

    def series(self, net: str) -> list[tuple[str, float]]:
        """A network's methods at their local fractions, in the map's order (by local fraction,
        flat first, then by name)."""
        d = self.rows[(self.rows.network == net) & (self.rows.series != SHARE)]
        return list(dict.fromkeys(zip(d.method, d.local_frac)))

    def points(self, net: str, method: str, local_frac: float) -> pd.DataFrame:
        """A method's global rate on a network at one local fraction, one row per bin."""
        d = self.rows
        return d[(d.network == net) & (d.method == method) & (d.local_frac == local_frac)].sort_values("bin")

    def name(self, method: str) -> str:
        """A method's label (a plugin's with its package and version)."""
        return self.labels.get(method, method)

    def label(self, net: str, method: str, local_frac: float) -> str:
        """A method's column in a network's table: with its local fraction where the network has
        runs at several."""
        lfs = {lf for _, lf in self.series(net)}
        return self.name(method) if len(lfs) == 1 else f"{self.name(method)} @ {local_frac:.2f}"


def check_bins(bins) -> None:
    """``report.bins`` is an integer >= 1 (:class:`~acopfbench.core.errors.ConfigError` naming it)."""
    checks.integer("report.bins", bins, lo=1)


def wilson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a share ``k / n`` at ``level``: NaN, NaN for ``n = 0``."""
    if n <= 0:
        return float("nan"), float("nan")
    z = NormalDist().inv_cdf(1 - (1 - level) / 2)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    lo, hi = max(0.0, centre - half), min(1.0, centre + half)
    return (0.0 if k == 0 else float(lo)), (1.0 if k == n else float(hi))  # exact ends, not 1 - 1e-16


def edges(load_factor: np.ndarray, bins: int) -> np.ndarray:
    """``bins`` equal-width bins over the observed range of ``load_factor`` (``bins + 1`` edges);
    one bin where every load has the same factor."""
    lo, hi = float(np.min(load_factor)), float(np.max(load_factor))
    return np.array([lo, hi]) if hi - lo <= 1e-12 * max(1.0, abs(hi)) else np.linspace(lo, hi, bins + 1)


def bin_of(load_factor: np.ndarray, e: np.ndarray) -> np.ndarray:
    """The bin of each load factor: ``[e_i, e_i+1)``, the last bin closed at the maximum."""
    return np.clip(np.searchsorted(e, np.asarray(load_factor, float), side="right") - 1, 0, len(e) - 2)


def global_hits(df: pd.DataFrame) -> np.ndarray:
    """Per test load, whether the final step reached the global (``global_rate`` of
    :data:`~acopfbench.reporting.intervals.STATS`, per load: 1.0 or 0.0)."""
    return np.asarray(STATS[kind_of(df)]["global_rate"].value(df), float)


def network(run) -> str:
    """A run's network in the map: its case and its load sampler, ``case22loop (glocal)``."""
    return f"{run.case} ({run.sampler})"


def _with_load_factor(runs: pd.DataFrame, load_instances) -> tuple[list[tuple[pd.Series, pd.DataFrame]], dict]:
    """The runs whose instances have ``load_factor`` (rows with a finite one), each with its
    table; the others' seeds per (network, method, local fraction, why)."""
    kept, gone = [], {}
    for _, r in runs.iterrows():
        df = load_instances(r)
        if df is not None and "load_factor" in df:
            df = df[np.isfinite(pd.to_numeric(df["load_factor"], errors="coerce").to_numpy(float))].copy()
        if df is None or "load_factor" not in df or not len(df):
            why = "instances not readable" if df is None else "no load_factor"
            gone.setdefault((network(r), r.method, float(r.local_frac), why), []).append(str(r.seed))
            continue
        if "n_optima" not in df:
            df["n_optima"] = -1
        kept.append((r, df))
    return kept, gone


def _gone_lines(gone: dict) -> list[str]:
    """The runs left out (:func:`_with_load_factor`), one line per network, method and local fraction."""
    return [f"{c} x {m} (local_frac {lf:.2f}): {len(s)} run(s), {why} (seeds {','.join(sorted(s, key=int))})"
            for (c, m, lf, why), s in sorted(gone.items())]


def _share_rows(tables: list[pd.DataFrame], e: np.ndarray, level: float) -> list[dict]:
    """Per bin: the network's distinct test loads and the share of those with 2+ optima (Wilson)."""
    key = ["sample"] if all("sample" in t for t in tables) else []
    loads = pd.concat([t[key + ["load_factor", "n_optima"]] for t in tables], ignore_index=True)
    loads = loads.assign(_lf=loads.load_factor.round(12)).drop_duplicates(key + ["_lf"])
    b = bin_of(loads.load_factor.to_numpy(float), e)
    n_opt = pd.to_numeric(loads.n_optima, errors="coerce").fillna(-1).to_numpy(float)
    rows = []
    for i in range(len(e) - 1):
        at = b == i
        known = at & (n_opt >= 0)
        n, k = int(known.sum()), int((known & (n_opt >= 2)).sum())
        lo, hi = wilson(k, n, level)
        rows.append({"bin": i, "series": SHARE, "n_loads": int(at.sum()), "n_known": n,
                     "value": k / n if n else np.nan, "lo": lo, "hi": hi, "interval": WILSON_LOADS})
    return rows


def _method_rows(items: list[tuple[pd.Series, pd.DataFrame]], e: np.ndarray, n_boot: int,
                 rng: np.random.Generator, level: float) -> list[dict]:
    """Per bin, a method's global rate at one local fraction: the mean over its seeds with loads in
    the bin, its interval the two-stage bootstrap (2+ seeds) or Wilson over the loads (1 seed)."""
    per_run = [(df, global_hits(df), bin_of(df.load_factor.to_numpy(float), e)) for _, df in items]
    rows = []
    for i in range(len(e) - 1):
        rates, pools, hits, n = [], [], 0, 0
        for df, hit, b in per_run:
            at = b == i
            if not at.any():
                continue
            rates.append(float(hit[at].mean()))
            hits, n = hits + int(hit[at].sum()), n + int(at.sum())
            pools.append(load_pool(df[at], ["global_rate"], n_boot, rng)["global_rate"])
        if len(rates) >= 2:
            (lo, hi), how = interval(pools, n_boot, rng, level), BOOT
        else:
            (lo, hi), how = wilson(hits, n, level), WILSON_ONE_SEED
        rows.append({"bin": i, "n_loads": n, "n_seeds": len(rates), "value": float(np.mean(rates)) if rates else np.nan,
                     "lo": lo, "hi": hi, "interval": how if rates else ""})
    return rows


def build(runs: pd.DataFrame, load_instances, command: str, bins: int = 8, n_boot: int = 1000, seed: int = 0,
          level: float = 0.95) -> RegimeMap:
    """The regime map of ``runs`` (the job runs, :func:`finished` keeps the latest FINISHED ones),
    each run's instances from ``load_instances(run)``; reproducible from ``seed`` for the same runs."""
    check_bins(bins)
    check_report_settings(n_boot, level, seed)
    runs = finished(runs)
    runs, left_out = one_configuration(runs)
    kept, gone = _with_load_factor(runs, load_instances) if len(runs) else ([], {})
    rng = np.random.default_rng(seed)
    out = []
    nets = sorted({(r.case, r.sampler) for r, _ in kept},
                  key=lambda k: (NETWORK_ORDER.get(k[0], 9), k[0], k[1] != PAPER_SAMPLER, k[1]))
    for case, smp in nets:
        items = [(r, df) for r, df in kept if (r.case, r.sampler) == (case, smp)]
        e = edges(np.concatenate([df.load_factor.to_numpy(float) for _, df in items]), bins)
        at = {"network": network(items[0][0]), "case": case, "sampler": smp}
        rows = [{**at, "method": "", "local_frac": np.nan, "n_seeds": np.nan, **row}
                for row in _share_rows([df for _, df in items], e, level)]
        by_point: dict[tuple[str, float], list] = {}
        for r, df in items:
            by_point.setdefault((r.method, float(r.local_frac)), []).append((r, df))
        for (m, lf) in sorted(by_point, key=lambda k: (k[1], k[0] != "flat", k[0])):
            grp = sorted(by_point[(m, lf)], key=lambda x: int(x[0].seed))
            rows += [{**at, "series": m, "method": m, "local_frac": lf, "n_known": np.nan, **row}
                     for row in _method_rows(grp, e, n_boot, rng, level)]
        for row in rows:
            row["lf_lo"], row["lf_hi"] = float(e[row["bin"]]), float(e[row["bin"] + 1])
        out += rows
    rows = pd.DataFrame(out, columns=COLUMNS)
    used = pd.DataFrame([r for r, _ in kept]) if kept else runs.iloc[0:0]
    labels = method_names(used) if len(used) else {}
    return RegimeMap(rows, used, command, n_bins=bins, level=level, networks=list(dict.fromkeys(rows.network)),
                     skipped=_gone_lines(gone), n_skipped=sum(len(s) for s in gone.values()), left_out=left_out,
                     labels=labels)


def finished(runs: pd.DataFrame) -> pd.DataFrame:
    """The latest FINISHED run per case, sampler, method, local fraction and seed of ``runs`` (the
    job runs of every status, :func:`acopfbench.reporting.paper_report.job_runs`; a frame without
    ``status`` is taken as FINISHED runs), each with its ``sampler`` (the paper's where none is
    recorded)."""
    if not len(runs):
        return runs
    s = runs["sampler"] if "sampler" in runs else pd.Series([None] * len(runs), index=runs.index)
    runs = runs.assign(sampler=s.where(s.notna() & (s.astype(str) != ""), PAPER_SAMPLER).astype(str))
    if "status" in runs:
        runs = runs[runs.status == "FINISHED"].drop(columns="status")
    keys = ["case", "sampler", "method", "local_frac", "seed"]
    return latest(runs.to_dict("records"), keys).sort_values(keys).reset_index(drop=True) if len(runs) else runs


def _cell(r: pd.Series | None, nd: int = 3) -> str:
    if r is None or not np.isfinite(r.value):
        return "-"
    s = f"{r.value:.{nd}f}"
    if np.isfinite(r.lo) and np.isfinite(r.hi):
        s += f" [{r.lo:.{nd}f}, {r.hi:.{nd}f}]"
    return s + ("*" if r.interval == WILSON_ONE_SEED else "")


def table(rm: RegimeMap, net: str) -> list[str]:
    """A network's table: one row per bin, its loads, the share and each method's global rate."""
    pts = rm.series(net)
    by = {(m, lf): {r.bin: r for _, r in rm.points(net, m, lf).iterrows()} for m, lf in pts}
    share = rm.share(net)
    lines = ["| load factor | n loads | 2+ optima share | " + " | ".join(rm.label(net, m, lf) for m, lf in pts) + " |",
             "|---|---|---|" + "---|" * len(pts)]
    for _, s in share.iterrows():
        close = "]" if s.bin == share.bin.max() else ")"
        known = f" ({int(s.n_known)} of {int(s.n_loads)} known)" if s.n_known < s.n_loads else ""
        cells = [_cell(by[p].get(s.bin)) for p in pts]
        lines.append(f"| [{s.lf_lo:.3f}, {s.lf_hi:.3f}{close} | {int(s.n_loads)} | {_cell(s)}{known} | "
                     + " | ".join(cells) + " |")
    return lines


def render(rm: RegimeMap, figure: str | None = None) -> str:
    """REGIME_MAP.md's text."""
    lines = ["# Regime map", "", f"Regenerate: `{rm.command}`", ""]
    if not len(rm.rows):
        lines += [NO_RUNS[0].upper() + NO_RUNS[1:] + ".", ""]
    else:
        lines += [f"From the FINISHED tracked runs whose per-test-load results have a load factor ({len(rm.runs)} "
                  f"runs). Per network, its test loads in {rm.n_bins} equal-width bins of the load factor (total "
                  "load over the nominal total) over their observed range. **2+ optima share**: the share of the "
                  "bin's distinct test loads with at least two distinct optima labelled (`n_optima`), with its "
                  f"{rm.level:.0%} Wilson interval over those loads (pooled over runs: the labels are the same for "
                  "every seed). **Global rate** per method (at a local fraction): the share of the bin's loads "
                  "solved to the labelled global optimum (cost within 1e-4 of it, as the leaderboard's), the mean "
                  f"over the seeds with loads in the bin, its {rm.level:.0%} interval a two-stage percentile "
                  "bootstrap over seeds and their loads in the bin (`acopfbench/reporting/intervals.py`); `*`: one "
                  "seed in the bin, a Wilson interval over its loads instead.", ""]
    for net in rm.networks:
        d = rm.share(net)
        runs = rm.runs[[network(r) == net for r in rm.runs.itertuples()]]
        lines += [f"## {net}", "", f"{int(d.n_loads.sum())} distinct test loads from {len(runs)} runs "
                  f"(seeds {','.join(str(s) for s in sorted({int(s) for s in runs.seed}))}); load factor "
                  f"{d.lf_lo.min():.3f} to {d.lf_hi.max():.3f}.", ""] + table(rm, net) + [""]
    if figure:
        lines += [f"![regime map]({figure})", ""]
    if rm.skipped:
        lines += ["Left out (no per-test-load load factor: tracked before it was recorded, or unreadable):", ""] + \
            [f"- {s}" for s in rm.skipped] + [""]
    if rm.left_out:
        lines += ["Left out (each method's seeds are one configuration, that of its latest run):", ""] + \
            [f"- {s}" for s in rm.left_out] + [""]
    return "\n".join(lines).rstrip("\n") + "\n"


def write(rm: RegimeMap, out: Path, figure_files: list[str]) -> list[str]:
    """``REGIME_MAP.md`` (showing the figure, the first PNG of ``figure_files``) and
    ``regime_map.csv`` (where there are rows) in ``out``; the files written, the figure's included."""
    out.mkdir(parents=True, exist_ok=True)
    png = next((f for f in figure_files if f.endswith(".png")), None)
    (out / "REGIME_MAP.md").write_text(render(rm, png))
    files = ["REGIME_MAP.md", *figure_files]
    if len(rm.rows):
        rm.rows.to_csv(out / "regime_map.csv", index=False)
        files.append("regime_map.csv")
    return files


def generate(uri: str, experiment: str, out_dir: str | Path, command: str, sweep: str | None = None,
             bins: int = 8, n_boot: int = 1000, level: float = 0.95, boot_seed: int = 0) -> dict:
    """``REGIME_MAP.md``, ``regime_map.csv`` and the figure ``regime_map`` (PNG, PDF) in ``out_dir``
    from the tracked runs (only those of ``sweep`` when given); ``command`` is written at its top.
    With no run that has a load factor, only REGIME_MAP.md, saying what to run (``message``)."""
    from acopfbench.reporting.paper_figures import instances
    from acopfbench.reporting.paper_report import job_runs
    from acopfbench.reporting.regime_map_figure import fig_regime_map
    check_bins(bins)
    check_report_settings(n_boot, level, boot_seed)
    out = Path(out_dir)
    runs = job_runs(uri, experiment, sweep)  # first: a store that cannot be read leaves no folder behind
    rm = build(runs, lambda r: instances(r, uri), command, bins=bins, n_boot=n_boot, seed=boot_seed, level=level)
    figs = fig_regime_map(rm, out) if len(rm.rows) else []
    files = write(rm, out, figs)
    return {"runs": int(len(rm.runs)), "networks": len(rm.networks), "skipped": rm.n_skipped,
            "report": str(out / "REGIME_MAP.md"), "files": files, "message": "" if len(rm.rows) else NO_RUNS}
