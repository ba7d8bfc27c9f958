"""``LEADERBOARD.md``: every method on every network, from tracked runs only.

One table per local fraction: one row per method (a plugin's named with its package and version),
one column group per network: global rate, mean cost ratio, median IPOPT iterations, the median
iteration and time ratios against the flat start on the same test loads (``> 1``: fewer
iterations / less time than flat), the convergence rate, the share of test loads with two or more
distinct optima and the global rate on those loads alone (the last two from the ``n_optima`` of
the per-test-load table; ``-`` for a run logged before it had one).  Each cell is the mean over
the point's seeds with its 95 % interval (:func:`acopfbench.reporting.intervals.aggregate`:
bootstrap over seeds and test loads); a cell with fewer than ``min_seeds`` seeds is marked and
listed under "Missing".

The numbers come from FINISHED runs only; a seed whose latest run FAILED (or was KILLED, or is
still RUNNING) and that has no finished run marks its cell (``failed (seeds 0,3)``), so a cell is
never silently empty: "no run" (nothing was run) is told apart from a failure.  The paper's tables
hold the runs drawn with its sampler (``uniform_per_bus``; a run logged before samplers existed
counts as one), and their "Missing" lists are about its three networks; the runs of another sampler
(``glocal``, ``profile``, ...) go to "Wide regimes", one table per sampler and local fraction.  The
commands that reproduce each cell (the jobs' own overrides, the seeds joined) close the file.
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from acopfbench.reporting.intervals import POINT, aggregate, fmt, metric_of
from acopfbench.reporting.run_reader import latest

#: a network's column group: (header, metric, decimals)
COLUMNS = [("global rate", "global_rate", 3), ("cost ratio", "cost_ratio_mean", 4),
           ("IPOPT iter. (median)", "ipopt_iter_median", 1), ("iter. vs flat", "iter_ratio_vs_flat_median", 2),
           ("time vs flat", "speedup_vs_flat_median", 2), ("convergence", "convergence_rate", 3),
           ("2+ optima", "multi_optima_rate", 3), ("global rate on 2+ optima", "multi_optima_global_rate", 3)]
METRICS = [m for _, m, _ in COLUMNS]
#: the columns added with the regimes, bootstrapped apart from the first five (whose intervals, drawn
#: from the same seeded stream as before, stay as they were) and, where a run's metrics.json lacks
#: them, computed from its test loads (:func:`fill_from_instances`)
REGIME_METRICS = ["convergence_rate", "multi_optima_rate", "multi_optima_global_rate"]
BASE_METRICS = [m for m in METRICS if m not in REGIME_METRICS]
NETWORK_ORDER = {"case22loop": 0, "case39": 1, "case118mod": 2}
#: the paper's networks: the ones its "Missing" lists are about
PAPER_NETWORKS = tuple(NETWORK_ORDER)
#: the paper's load sampler (conf/data/sampler/uniform_per_bus.yaml)
PAPER_SAMPLER = "uniform_per_bus"
#: a cell: network, method, local fraction and load sampler
CELL = [*POINT, "sampler"]
#: overrides that do not change a run's results (where it logs, caches, how many processes), left
#: out of the reproducing command
NOT_RESULTS = ("tracking.", "hydra.", "parallel.", "data.cache_dir", "progress", "seed")


@dataclass
class Leaderboard:
    """The leaderboard's cells (:func:`acopfbench.reporting.intervals.aggregate` rows, one per
    network, method, local fraction and sampler), its finished runs, the cells' unfinished seeds
    and what reproduces it.  ``methods`` and ``networks``: those of the paper's regime."""

    points: pd.DataFrame
    runs: pd.DataFrame
    command: str
    min_seeds: int = 5
    level: float = 0.95
    methods: list[str] = field(default_factory=list)
    networks: list[str] = field(default_factory=list)
    left_out: list[str] = field(default_factory=list)  # cells whose runs of an older configuration were left out
    #: one row per cell and status: :data:`CELL`, ``status`` (FAILED, KILLED, RUNNING, ...) and
    #: ``seeds`` (comma-separated), the seeds whose latest run has it and that have no finished run
    unfinished: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=[*CELL, "status", "seeds"]))
    n_read: int = 0  # the finished runs read (latest per cell and seed), those of older configurations included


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
    """The leaderboard of ``runs``: the job runs of every status
    (:func:`acopfbench.reporting.paper_report.job_runs`; a frame without ``status`` is taken as
    FINISHED runs, :func:`~acopfbench.reporting.paper_report.load_runs`).  The latest FINISHED run
    per cell and seed gives the numbers, each cell from the runs of one configuration
    (:func:`one_configuration`); the seeds whose latest run did not finish mark their cells."""
    runs = runs.assign(sampler=_samplers(runs)) if len(runs) else runs
    done = runs[runs.status == "FINISHED"].drop(columns="status") if "status" in runs else runs
    done = latest(done.to_dict("records"), [*CELL, "seed"]) if len(done) else done
    n_read = len(done)
    done, left_out = one_configuration(done)
    load = _memo(load_instances)
    done = fill_from_instances(done, load, REGIME_METRICS)
    points = _points(done, load, n_boot, seed, level)
    lb = Leaderboard(points, done, command, min_seeds, level, left_out=left_out,
                     unfinished=unfinished_seeds(runs, done), n_read=n_read)
    lb.networks, lb.methods = networks(lb, PAPER_SAMPLER), methods(lb, PAPER_SAMPLER)
    return lb


def _samplers(runs: pd.DataFrame) -> pd.Series:
    """Each run's sampler; the paper's where none is recorded (a run from before samplers)."""
    s = runs["sampler"] if "sampler" in runs else pd.Series([None] * len(runs), index=runs.index)
    return s.where(s.notna() & (s.astype(str) != ""), PAPER_SAMPLER).astype(str)


def _memo(load_instances):
    """``load_instances`` read once per run (by ``run_id``): both bootstraps and the filling of
    the regime metrics read the same tables."""
    cache: dict = {}

    def load(r):
        key = r.get("run_id")
        if not isinstance(key, str):
            return load_instances(r)
        if key not in cache:
            cache[key] = load_instances(r)
        return cache[key]
    return load


def fill_from_instances(runs: pd.DataFrame, load_instances, names: list[str]) -> pd.DataFrame:
    """``runs`` with each metric of ``names`` that a run did not log computed from its test loads
    (:func:`acopfbench.reporting.intervals.metric_of`; NaN where its table lacks the columns or
    cannot be read), so that a one-seed cell, whose instances
    :func:`~acopfbench.reporting.intervals.aggregate` does not read, has them too."""
    if not len(runs):
        return runs
    runs = runs.copy()
    for m in names:
        if m not in runs:
            runs[m] = np.nan
    for i, r in runs.iterrows():
        todo = [m for m in names if not finite(r[m])]
        d = load_instances(r) if todo else None
        for m in todo:
            runs.at[i, m] = metric_of(d, m) if d is not None and len(d) else np.nan
    return runs


def _points(runs: pd.DataFrame, load, n_boot: int, seed: int, level: float) -> pd.DataFrame:
    """The cells, one :func:`aggregate` per sampler; the regime metrics bootstrapped in a second
    pass, so the first five columns' intervals are those their seeded stream always gave."""
    parts = []
    for smp, grp in runs.groupby("sampler", sort=True) if len(runs) else []:
        base = aggregate(grp, load, metrics=BASE_METRICS, n_boot=n_boot, seed=seed, level=level)
        extra = aggregate(grp, load, metrics=REGIME_METRICS, n_boot=n_boot, seed=seed, level=level)
        new = [c for c in extra.columns if c not in base.columns]
        parts.append(base.merge(extra[POINT + new], on=POINT, how="left").assign(sampler=smp))
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=CELL)


def unfinished_seeds(jobs: pd.DataFrame, done: pd.DataFrame) -> pd.DataFrame:
    """Per cell and status (:attr:`Leaderboard.unfinished`), the seeds whose latest run (of any
    status) did not finish and that have no finished run among ``done`` (the cells' runs)."""
    cols = [*CELL, "status", "seeds"]
    if not len(jobs) or "status" not in jobs:
        return pd.DataFrame(columns=cols)
    last = latest(jobs[[*CELL, "seed", "status", "start_time"]].to_dict("records"), [*CELL, "seed"])
    have = set(map(tuple, done[[*CELL, "seed"]].itertuples(index=False))) if len(done) else set()
    last = last[(last.status != "FINISHED")
                & ~pd.Series([tuple(t) in have for t in last[[*CELL, "seed"]].itertuples(index=False)],
                             index=last.index, dtype=bool)]
    rows = [{**dict(zip([*CELL, "status"], key)), "seeds": ",".join(str(int(s)) for s in sorted(grp.seed))}
            for key, grp in last.groupby([*CELL, "status"], sort=True, dropna=False)]
    return pd.DataFrame(rows, columns=cols)


def one_configuration(runs: pd.DataFrame) -> tuple[pd.DataFrame, list[str]]:
    """Per cell (network, method, local fraction, sampler), only the runs of the configuration of
    its latest run (``point_key``: the logged settings without the seed,
    :func:`acopfbench.reporting.run_reader.point_key`), so a cell never mixes seeds run with
    different settings (a changed default); the cells that lost runs, as lines."""
    if not len(runs) or "point_key" not in runs:
        return runs, []
    if "sampler" not in runs:
        runs = runs.assign(sampler=_samplers(runs))
    keep, notes = [], []
    for (case, method, lf, smp), grp in runs.groupby(CELL, sort=True):
        same = grp[grp.point_key == grp.sort_values("start_time").point_key.iloc[-1]]
        gone = grp[~grp.index.isin(same.index)]
        if len(gone):
            where = f"local_frac {lf:.2f}" + (f", {smp}" if smp != PAPER_SAMPLER else "")
            notes.append(f"{case} x {method} ({where}): {len(gone)} run(s) of an earlier configuration "
                         f"left out (seeds {','.join(str(s) for s in sorted(gone.seed))}, not rerun with the latest)")
        keep.append(same)
    return pd.concat(keep, ignore_index=True), notes


def paper_view(lb: Leaderboard) -> Leaderboard:
    """The leaderboard of the paper's regime alone (for its figure)."""
    def own(df):
        return df[df.sampler == PAPER_SAMPLER] if len(df) and "sampler" in df else df
    return replace(lb, points=own(lb.points), runs=own(lb.runs), unfinished=own(lb.unfinished), left_out=[])


def networks(lb: Leaderboard, sampler: str) -> list[str]:
    """The networks with a run (finished or not) drawn with ``sampler``, the paper's first."""
    nets = {c for df in (lb.runs, lb.unfinished) if len(df) for c in df[df.sampler == sampler].case}
    return sorted(nets, key=lambda c: (NETWORK_ORDER.get(c, 9), c))


def methods(lb: Leaderboard, sampler: str) -> list[str]:
    """The methods with a run drawn with ``sampler``: baselines first (flat, then by name), then
    the others by name."""
    ms = sorted({m for df in (lb.runs, lb.unfinished) if len(df) for m in df[df.sampler == sampler].method})
    return [m for m in ("flat",) if m in ms] + [m for m in ms if m != "flat"]


def sections(lb: Leaderboard) -> list[tuple[str, float]]:
    """The tables, as (sampler, local fraction): the paper's first, then the others by name."""
    keys = {(s, float(f)) for df in (lb.points, lb.unfinished) if len(df) for s, f in zip(df.sampler, df.local_frac)}
    return sorted(keys, key=lambda k: (k[0] != PAPER_SAMPLER, k[0], k[1]))


def _cell(pt: pd.Series | None, metric: str, nd: int, min_seeds: int) -> str:
    if pt is None:
        return "-"
    s = fmt(pt, metric, nd)
    k = int(pt.n_seeds)
    return s if k >= min_seeds or s == "-" else f"{s} ({k} seed{'s' * (k > 1)})"


def _of(df: pd.DataFrame, sampler: str, local_frac: float) -> pd.DataFrame:
    return df[(df.sampler == sampler) & (df.local_frac == local_frac)] if len(df) else df


def marks(lb: Leaderboard, local_frac: float, sampler: str = PAPER_SAMPLER) -> dict[tuple[str, str], str]:
    """(network, method) -> what its unfinished seeds were: ``failed (seeds 0,3)``, ``killed (...)``."""
    out: dict[tuple[str, str], list[str]] = {}
    for _, r in _of(lb.unfinished, sampler, local_frac).iterrows():
        out.setdefault((r.case, r.method), []).append(f"{str(r.status).lower()} (seeds {r.seeds})")
    return {k: "; ".join(v) for k, v in out.items()}


def table(lb: Leaderboard, local_frac: float, sampler: str = PAPER_SAMPLER) -> list[str]:
    """The table of one sampler and local fraction: a row per method, a column group per network;
    a cell with unfinished seeds says so in its first column."""
    by = {(r.case, r.method): r for _, r in _of(lb.points, sampler, local_frac).iterrows()}
    mk = marks(lb, local_frac, sampler)
    nets = networks(lb, sampler)
    labels = method_names(lb.runs) if len(lb.runs) else {}
    head = "| method | " + " | ".join(f"{net}: {h}" for net in nets for h, _, _ in COLUMNS) + " |"
    lines = [head, "|---|" + "---|" * (len(COLUMNS) * len(nets))]
    for m in methods(lb, sampler):
        if not any((n, m) in by or (n, m) in mk for n in nets):
            continue
        cells = []
        for n in nets:
            group = [_cell(by.get((n, m)), metric, nd, lb.min_seeds) for _, metric, nd in COLUMNS]
            if (n, m) in mk:
                group[0] = mk[(n, m)] if group[0] == "-" else f"{group[0]} {mk[(n, m)]}"
            cells += group
        lines.append(f"| {labels.get(m, m)} | " + " | ".join(cells) + " |")
    return lines


def missing(lb: Leaderboard, local_frac: float, sampler: str = PAPER_SAMPLER) -> list[str]:
    """The cells (network x method: the paper's three networks for its sampler, the sampler's own
    otherwise; every method of the sampler) with fewer than ``min_seeds`` finished seeds: the
    seeds they have, those that failed, or "no run" where none was ever run."""
    by = {(r.case, r.method): r for _, r in _of(lb.points, sampler, local_frac).iterrows()}
    mk = marks(lb, local_frac, sampler)
    nets = PAPER_NETWORKS if sampler == PAPER_SAMPLER else networks(lb, sampler)
    out = []
    for n in nets:
        for m in methods(lb, sampler):
            r, tail = by.get((n, m)), f"; {mk[(n, m)]}" if (n, m) in mk else ""
            if r is None:
                out.append(f"{n} x {m}: {'no finished run' if tail else 'no run'}{tail}")
            elif int(r.n_seeds) < lb.min_seeds:
                out.append(f"{n} x {m}: {int(r.n_seeds)} of {lb.min_seeds} seeds (seeds {r.seeds}){tail}")
    return out


def n_missing(lb: Leaderboard) -> int:
    """How many cells the leaderboard lists as missing, over all its tables."""
    return sum(len(missing(lb, lf, smp)) for smp, lf in sections(lb))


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
        kept += [f"data/sampler={r.sampler}"] if r.get("sampler", PAPER_SAMPLER) != PAPER_SAMPLER else []
        kept += [f"data.n_samples={r.n_samples}"] if r.get("n_samples") else []
    kept = [o.replace("\\:", ":") for o in kept]
    return "acopfbench -m " + " ".join(shlex.quote(o) for o in kept) + f" seed={','.join(map(str, seeds))}"


def commands(lb: Leaderboard) -> list[str]:
    """The Commands table: one row per cell with finished runs, the paper's regime first."""
    lines = ["| network | sampler | local frac | method | seeds | command |", "|---|---|---|---|---|---|"]
    runs = lb.runs if "sampler" in lb.runs or not len(lb.runs) else lb.runs.assign(sampler=PAPER_SAMPLER)
    cells = sorted(runs.groupby(["case", "sampler", "local_frac", "method"]) if len(runs) else [],
                   key=lambda kg: (kg[0][1] != PAPER_SAMPLER, kg[0][1]))  # the paper's regime first
    for (n, smp, lf, m), grp in cells:
        lines.append(f"| {n} | {smp} | {lf:.2f} | {m} | {len(grp)} | `{cell_command(grp)}` |")
    return lines


HEADER = (
    "From the tracked runs ({n} FINISHED runs give the numbers: the latest per network, method, local fraction, "
    "sampler and seed). Each cell: the mean over the seeds, with its {level:.0%} interval in brackets (two-stage "
    "bootstrap over seeds and test loads, `acopfbench/reporting/intervals.py`); a cell with fewer than {min_seeds} "
    "seeds says how many it has. Global rate: share of test loads solved to the labelled global optimum (1e-4); "
    "cost ratio: final cost / global cost over the converged loads; IPOPT iter.: median iterations of the final "
    "solve; iter. / time vs flat: median over test loads of the flat start's iterations (time) over the method's "
    "(time with its inference), both solved with the same IPOPT options (> 1: the method is faster); convergence: "
    "share of test loads whose final solve (baker2020: its power flow) converged; 2+ optima: share of test loads "
    "with two or more distinct optima labelled (`n_optima` of the run's per-test-load table, over the loads whose "
    "count is known); global rate on 2+ optima: the global rate over those loads alone, where the choice of "
    "optimum is at stake (`-`: no such load, or a run logged before it recorded `n_optima`). baker2020's final "
    "step is a power flow, not IPOPT (its cost ratio is that of its predicted dispatch, its IPOPT columns are "
    "empty). A seed whose latest run FAILED (KILLED, still RUNNING) and that has no finished run marks its cell, "
    "e.g. `failed (seeds 0,3)`; \"no run\": none was run. The tables under a local fraction hold the paper's "
    "regime (loads drawn by `uniform_per_bus`, runs from before samplers included); those of any other sampler "
    "are under \"Wide regimes\".")


def _section(lb: Leaderboard, sampler: str, lf: float, level: str) -> list[str]:
    title = f"local_frac = {lf:.2f}" if sampler == PAPER_SAMPLER else f"{sampler}, local_frac = {lf:.2f}"
    lines = [f"{level} {title}", ""] + table(lb, lf, sampler) + [""]
    gone = missing(lb, lf, sampler)
    return lines + (["Missing (fewer than the seeds asked for):", ""] + [f"- {g}" for g in gone] + [""] if gone
                    else ["No cell is missing.", ""])


def render(lb: Leaderboard, figure: str | None = None) -> str:
    """LEADERBOARD.md's text: the paper's tables, its figure, the wide regimes' tables, the runs
    left out and the commands."""
    lines = ["# Leaderboard", "", f"Regenerate: `{lb.command}`", "",
             HEADER.format(n=len(lb.runs), level=lb.level, min_seeds=lb.min_seeds), ""]
    secs = sections(lb)
    for smp, lf in [k for k in secs if k[0] == PAPER_SAMPLER]:
        lines += _section(lb, smp, lf, "##")
    if figure:
        lines += [f"![leaderboard]({figure})", ""]
    wide = [k for k in secs if k[0] != PAPER_SAMPLER]
    if wide:
        lines += ["## Wide regimes", "", "The runs whose loads were drawn by another sampler than the paper's "
                  "(`data/sampler=...`, e.g. `experiment=wide`): one table per sampler and local fraction.", ""]
        for smp, lf in wide:
            lines += _section(lb, smp, lf, "###")
    if lb.left_out:
        lines += ["Left out (each cell is one configuration, that of its latest run):", ""] + \
            [f"- {n}" for n in lb.left_out] + [""]
    lines += ["## Commands", "", "Each cell's jobs, with the overrides that change results (tracking, cache, "
              "process and sweep-folder settings left out) and its seeds as one sweep:", ""] + commands(lb)
    return "\n".join(lines).rstrip("\n") + "\n"


def write(lb: Leaderboard, out: Path, figure_files: list[str]) -> list[str]:
    """``LEADERBOARD.md`` (showing the figure, the first PNG of ``figure_files``) and
    ``leaderboard.csv`` (one row per cell, every sampler) in ``out``; the files written, the
    figure's included."""
    out.mkdir(parents=True, exist_ok=True)
    png = next((f for f in figure_files if f.endswith(".png")), None)
    (out / "LEADERBOARD.md").write_text(render(lb, png))
    files = ["LEADERBOARD.md", *figure_files]
    if len(lb.points):
        cols = ["case", "method", "local_frac", "sampler", "n_seeds", "seeds", "n_test"] + \
            [c for m in METRICS for c in (m, f"{m}_lo", f"{m}_hi") if c in lb.points]
        lb.points[[c for c in cols if c in lb.points]].to_csv(out / "leaderboard.csv", index=False)
        files.append("leaderboard.csv")
    return files


def finite(x) -> bool:
    try:
        return bool(np.isfinite(float(x)))
    except (TypeError, ValueError):
        return False
