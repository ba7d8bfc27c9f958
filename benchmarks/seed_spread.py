"""The CI regression's tolerances from the measured seed spread and the number of test loads.

    OMP_NUM_THREADS=1 python benchmarks/seed_spread.py --sweep-dir runs/paper5/grid [--ci-seeds 0,1,2,3,4]
                                                      [--ci-dir runs/seed_spread] [--out benchmarks/RESULTS_seed_spread.md]

tests/test_regression.py runs four 22-bus points at a reduced size (``experiment=ci``: 300
samples, so 30 test loads, 270 training loads, 200 epochs; seed 0) and compares them with
tests/regression_baseline.json.  A change of the code that leaves the methods as good as they
were still moves these numbers, as a change of seed does (other random numbers, another
training trajectory); a tolerance below that spread flags noise, one far above it misses real
regressions.  Per CI point and checked metric this script derives:

1. **From the paper grid over 5 seeds** (``--sweep-dir``: the job folders of
   ``experiment=paper seed=0,1,2,3,4``; the 22-bus points at local_frac 0 and 1 are the CI's
   points at the paper's size, n = 400 test loads): the SD of the run metric between seeds,
   ``sd_seed``, and the pooled SD of the per-load values within a run, ``sd_load`` (the ratio
   of a load, or its 0/1 indicator for a rate).  The seeds' spread splits into a part from the
   model, ``sd_model^2 = max(sd_seed^2 - sd_load^2 / n, 0)``, and one from which loads are tested;
   at the CI's n_ci = 30 loads ``sd_ci = sqrt(sd_model^2 + sd_load^2 / n_ci)``.  Two independent
   runs differ by ``sqrt(2) sd_ci`` in SD, so ``tol_spread = 1.96 sqrt(2) sd_ci`` (95 %,
   two-sided).
2. **A floor where the seeds show no spread at all**: a rate at 1.000 on every load of every
   seed has sd 0; its failure probability is then bounded by the 95 % Clopper-Pearson upper
   bound ``p_up`` from the pooled loads, and ``tol_binomial = q/n_ci`` with q the 95 % quantile
   of Binomial(n_ci, p_up) failures.  A cost ratio's floor is GLOBAL_RTOL (1e-4): below it two
   solves are the same optimum to the solver's tolerance.
3. **A check at the CI's own size** (``--ci-seeds``): the four CI points run over those seeds
   in-process (as the test does, ``experiment=ci``, seed overridden; resumable in ``--ci-dir``),
   ``tol_ci_runs = 1.96 sqrt(2) sd`` of their values, since the smaller training set may spread
   more than the test-load count alone implies; seed 0 also checks that the baseline reproduces.

The derived tolerance is the largest of 1-3, over the points that share a key of the test
(``lagrangian_cost_ratio``: lagrangian cost ratio at 0 and 1; ``global_rate``: lagrangian global
and convergence rates; ``baker_cost_ratio``).  The test then uses ``min(derived, today's)``: a
derived tolerance above today's is reported, not applied (no tolerance is loosened by this).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from scipy import stats  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from acopfbench.reporting.intervals import STATS, kind_of  # noqa: E402
from acopfbench.core.tolerances import GLOBAL_RTOL  # noqa: E402

Z = 1.96
N_CI = 30  # experiment=ci: 300 samples, data.test_frac 0.1
CI_POINTS = [("lagrangian", 0.0), ("lagrangian", 1.0), ("baker2020", 0.0), ("baker2020", 1.0)]
#: test key -> the (method, metric) pairs it bounds, as tests/test_regression.py applies them
KEYS = {"lagrangian_cost_ratio": [("lagrangian", "cost_ratio_mean")],
        "global_rate": [("lagrangian", "global_rate"), ("lagrangian", "convergence_rate")],
        "baker_cost_ratio": [("baker2020", "cost_ratio_mean")]}
RATES = ("global_rate", "convergence_rate")
BASELINE = REPO / "tests" / "regression_baseline.json"


def read_grid(sweep_dir: Path) -> pd.DataFrame:
    """The finished 22-bus jobs of the CI's points in a sweep folder (Baker with the paper's
    mapping, as the baseline): one row per job with its instances."""
    from omegaconf import OmegaConf
    rows = []
    for job in sorted(sweep_dir.iterdir(), key=lambda p: (len(p.name), p.name)):
        if not (job / "metrics.json").exists() or not (job / "instances.parquet").exists():
            continue
        cfg = OmegaConf.load(job / "config.yaml")
        if str(cfg.case) not in ("22", "case22loop"):
            continue
        point = (cfg.method.name, float(cfg.local_frac))
        if point not in CI_POINTS or (point[0] == "baker2020" and cfg.method.get("output_map") != "bounds"):
            continue
        rows.append({"method": point[0], "local_frac": point[1], "seed": int(cfg.seed), "job": job.name,
                     "metrics": json.loads((job / "metrics.json").read_text()),
                     "instances": pd.read_parquet(job / "instances.parquet")})
    return pd.DataFrame(rows)


def per_load(df: pd.DataFrame, metric: str) -> np.ndarray:
    """The per-load values whose mean is ``metric`` (the loads its mask keeps)."""
    st = STATS[kind_of(df)][metric]
    v = st.value(df)
    return v[st.mask(df)] if st.mask else v


def from_grid(grid: pd.DataFrame, method: str, lf: float, metric: str) -> dict:
    g = grid[(grid.method == method) & (grid.local_frac == lf)].sort_values("seed")
    vals = np.array([m[metric] for m in g.metrics], float)
    loads = [per_load(d, metric) for d in g.instances]
    n = float(np.mean([len(d) for d in g.instances])) if len(g) else np.nan
    sd_seed = float(np.std(vals, ddof=1)) if len(vals) > 1 else np.nan
    sd_load = float(np.sqrt(np.mean([np.var(x, ddof=1) for x in loads]))) if loads else np.nan
    sd_model = float(np.sqrt(max(sd_seed**2 - sd_load**2 / n, 0.0))) if len(vals) > 1 else np.nan
    sd_ci = float(np.sqrt(sd_model**2 + sd_load**2 / N_CI))
    out = {"seeds": g.seed.tolist(), "values": vals.tolist(), "n_test": n, "sd_seed": sd_seed, "sd_load": sd_load,
           "sd_model": sd_model, "sd_ci": sd_ci, "tol_spread": Z * np.sqrt(2) * sd_ci}
    if metric in RATES:
        fails = int(sum(np.sum(x < 0.5) for x in loads))
        total = int(sum(len(x) for x in loads))
        p_up, floor = binomial_floor(fails, total)
        out.update(fails=fails, loads=total, p_up=p_up, tol_floor=floor, floor="binomial")
    else:
        out.update(tol_floor=GLOBAL_RTOL, floor="GLOBAL_RTOL")
    return out


def binomial_floor(fails: int, loads: int) -> tuple[float, float]:
    """The 95 % Clopper-Pearson upper bound ``p_up`` of a failure probability seen ``fails`` times
    in ``loads``, and the share of the CI's n_ci loads that fail at the 95 % quantile of
    Binomial(n_ci, p_up)."""
    if not loads:
        return float("nan"), float("nan")
    p_up = float(stats.beta.ppf(0.95, fails + 1, loads - fails))
    return p_up, float(stats.binom.ppf(0.95, N_CI, p_up)) / N_CI


def ceil2(x: float) -> float:
    """``x`` rounded up to two significant digits (a tolerance is never rounded tighter)."""
    if not np.isfinite(x) or x <= 0:
        return x
    e = np.floor(np.log10(x)) - 1
    return float(np.ceil(x / 10**e - 1e-9) * 10**e)


def run_ci(seeds: list[int], ci_dir: Path) -> pd.DataFrame:
    """The CI points over ``seeds`` at the CI's size, resumable (a finished run is read back)."""
    from hydra import compose, initialize_config_dir

    from acopfbench.app.schema import register
    from acopfbench.bench.experiment import run
    register()
    rows = []
    for method, lf in CI_POINTS:
        for s in seeds:
            d = ci_dir / f"{method}-lf{lf}-s{s}"
            f = d / "metrics.json"
            fresh = not f.exists()
            if fresh:
                t0 = time.perf_counter()
                with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
                    cfg = compose("config", overrides=[
                        "experiment=ci", f"method={method}", f"local_frac={lf}", f"seed={s}", "tracking.enabled=false",
                        f"data.cache_dir={ci_dir / 'datasets'}", "parallel.n_jobs=1", "progress=false",
                        *(["method.output_map=bounds"] if method == "baker2020" else [])])
                run(cfg, d, progress=False)
                print(f"[seed_spread] CI point {method}@{lf} seed {s}: {time.perf_counter() - t0:.1f} s", flush=True)
            rows.append({"method": method, "local_frac": lf, "seed": s, "fresh": fresh, "metrics": json.loads(f.read_text()),
                         "instances": pd.read_parquet(d / "instances.parquet")})
    return pd.DataFrame(rows)


def derive(grid: pd.DataFrame, ci: pd.DataFrame | None) -> tuple[list[dict], dict]:
    base = json.loads(BASELINE.read_text())
    rows, keys = [], {}
    for key, pairs in KEYS.items():
        parts = []
        for method, metric in pairs:
            for m2, lf in CI_POINTS:
                if m2 != method:
                    continue
                r = {"key": key, "method": method, "local_frac": lf, "metric": metric,
                     **from_grid(grid, method, lf, metric)}
                if ci is not None and len(ci):
                    c = ci[(ci.method == method) & (ci.local_frac == lf)].sort_values("seed")
                    v = np.array([m[metric] for m in c.metrics], float)
                    r["ci_values"] = v.tolist()
                    r["ci_seeds"] = c.seed.tolist()
                    r["tol_ci_runs"] = float(Z * np.sqrt(2) * np.std(v, ddof=1)) if len(v) > 1 else np.nan
                    if metric in RATES:
                        loads = [per_load(d, metric) for d in c.instances]
                        r["ci_fails"] = int(sum(np.sum(x < 0.5) for x in loads))
                        r["ci_loads"] = int(sum(len(x) for x in loads))
                        r["ci_p_up"], r["tol_ci_binomial"] = binomial_floor(r["ci_fails"], r["ci_loads"])
                    s0 = c[c.seed == 0]
                    ref = base["points"][f"{method}@{lf}"][metric]
                    r["seed0_vs_baseline"] = float(s0.metrics.iloc[0][metric] - ref) if len(s0) else np.nan
                cands = {"paper-grid spread": r["tol_spread"], "floor": r["tol_floor"],
                         "CI-size runs' spread": r.get("tol_ci_runs", np.nan),
                         "CI-size binomial": r.get("tol_ci_binomial", np.nan)}
                r["tol_derived"] = float(np.nanmax(list(cands.values())))
                r["from"] = max((v, k) for k, v in cands.items() if np.isfinite(v))[1]
                rows.append(r)
                parts.append(r["tol_derived"])
        today = float(base["tolerances"][key])
        derived = ceil2(float(max(parts))) if parts else np.nan
        keys[key] = {"derived": derived, "today": today, "applied": min(derived, today),
                     "verdict": "tighter: applied" if derived < today else
                     "looser than today's: today's kept (not loosened)" if derived > today else "equal"}
    return rows, keys


def _g(x, nd=3) -> str:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return "-"
    return "-" if not np.isfinite(x) else f"{x:.{nd}g}"


def write(rows: list[dict], keys: dict, out: Path, args, ci_time: float | None, n_fresh: int = 0) -> None:
    la = os.getloadavg()[0]
    lines = ["# The CI regression's tolerances from the seed spread", "",
             f"Generated by `python benchmarks/seed_spread.py --sweep-dir {args.sweep_dir}"
             f"{' --ci-seeds ' + args.ci_seeds if args.ci_seeds else ''}` on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} "
             f"(1-min load average {la:.2f}; the derivation is in the script's docstring). CI size: n_ci = {N_CI} test "
             "loads (`experiment=ci`); z = 1.96; tolerances for the difference of two independent runs "
             "(sqrt(2) x SD).", "",
             "## Per point and metric", "",
             "| key | point | metric | seeds (paper grid) | values | n test | sd_seed | sd_load | sd_model | sd at n_ci "
             "| tol_spread | floor | CI-size runs (seeds) | tol_ci_runs | CI-size binomial | seed 0 - baseline | tol derived "
             "| from |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        floor = (f"{_g(r['tol_floor'])} ({r['floor']}"
                 + (f": {r['fails']} fails in {r['loads']} loads, p_up {_g(r['p_up'])})" if r["floor"] == "binomial" else ")"))
        ci = (", ".join(f"{v:.6g}" for v in r.get("ci_values", [])) + f" ({','.join(map(str, r.get('ci_seeds', [])))})"
              if r.get("ci_values") else "not run")
        cib = (f"{_g(r['tol_ci_binomial'])} ({r['ci_fails']} fails in {r['ci_loads']} loads, p_up {_g(r['ci_p_up'])})"
               if "tol_ci_binomial" in r else "-")
        lines.append(f"| {r['key']} | {r['method']}@{r['local_frac']} | {r['metric']} | {','.join(map(str, r['seeds']))} | "
                     f"{', '.join(f'{v:.6g}' for v in r['values'])} | {_g(r['n_test'])} | {_g(r['sd_seed'])} | "
                     f"{_g(r['sd_load'])} | {_g(r['sd_model'])} | {_g(r['sd_ci'])} | {_g(r['tol_spread'])} | {floor} | "
                     f"{ci} | {_g(r.get('tol_ci_runs'))} | {cib} | {_g(r.get('seed0_vs_baseline'))} | "
                     f"{_g(r['tol_derived'])} | {r['from']} |")
    notes = [f"- {r['method']}@{r['local_frac']} {r['metric']}: the CI-size runs spread "
             f"{r['tol_ci_runs'] / r['tol_spread']:.1f}x what the paper grid implies at {N_CI} loads (their training "
             "set is 270 loads, not 3600: the model spreads more, not only the test set)"
             for r in rows if r.get("from") == "CI-size runs' spread" and r["tol_spread"] > 0]
    if notes:
        lines += ["", "Where the extrapolation falls short:", "", *notes]
    lines += ["", "## Tolerances of tests/test_regression.py", "",
              "| key | derived (largest over its points) | today's (regression_baseline.json) | applied | |",
              "|---|---|---|---|---|"]
    for k, v in keys.items():
        lines.append(f"| {k} | {_g(v['derived'], 4)} | {_g(v['today'], 4)} | {_g(v['applied'], 4)} | {v['verdict']} |")
    if ci_time is not None:
        lines += ["", f"CI-size runs: {n_fresh} run now, the others read back from `--ci-dir`; {ci_time:.0f} s of "
                      "wall time for this step (each CI-size run takes about 10-15 s here)."]
    lines += ["", "```json", json.dumps({k: v["applied"] for k, v in keys.items()}, indent=2), "```", ""]
    out.write_text("\n".join(lines))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sweep-dir", required=True, type=Path, help="job folders of experiment=paper over seeds")
    ap.add_argument("--ci-seeds", default="", help="comma-separated seeds to run the CI points at their size")
    ap.add_argument("--ci-dir", default=REPO / "runs" / "seed_spread", type=Path)
    ap.add_argument("--out", default=REPO / "benchmarks" / "RESULTS_seed_spread.md", type=Path)
    args = ap.parse_args()
    if not args.sweep_dir.is_dir():
        ap.error(f"--sweep-dir {args.sweep_dir}: no such folder (the job folders of experiment=paper seed=0,1,2,3,4)")
    grid = read_grid(args.sweep_dir)
    if not len(grid):
        ap.error(f"--sweep-dir {args.sweep_dir}: no finished 22-bus job of the CI's points")
    ci, ci_time = None, None
    if args.ci_seeds:
        t0 = time.perf_counter()
        ci = run_ci([int(s) for s in args.ci_seeds.split(",")], args.ci_dir)
        ci_time = time.perf_counter() - t0
    rows, keys = derive(grid, ci)
    write(rows, keys, args.out, args, ci_time, int(ci.fresh.sum()) if ci is not None else 0)
    print(json.dumps(keys, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
