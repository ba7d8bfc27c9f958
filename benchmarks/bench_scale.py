"""Benchmark: learned starts at scale, through the suite's harness, against the paired flat and
default starts and the oracle (issue 12).

    OMP_NUM_THREADS=1 nice -n 10 .venv/bin/python benchmarks/bench_scale.py --case PATH \
        [--n-samples 400] [--variation 0.01 | --sampler YAML] [--test-frac F] [--study-loads 20] [--tag NAME]

For one network (a MATPOWER file) it runs, each through :func:`acopfbench.bench.experiment.run_job`
(dataset from the cache, ``data.lagrangian_variants=[]``, ``data.certificate=false``, discovery
from the flat start only; ``data.test_frac`` 0.1, seed 0, so every run has the same test loads):

1. ``method=regression_pd`` (load -> x, lam_g, lam_x by PCA + ridge; primal-dual warm start with
   the ``tuned`` options) with ``solver.baselines=[flat,default]``: the paired baselines;
2. ``method=regression_pd method.dual=false`` (the full primal point only, near-optimum options);
3. ``method=oracle_label method.dual=false`` and ``method=oracle_label`` (the exact primal, the
   exact primal-dual point of each test load: its global label's stored x, lam_g, lam_x, the same
   point the suite's ``oracle`` obtains by re-solving, without that re-solve);

runs 2 and 3 without baselines, their speed-ups quoted against run 1's paired baselines on the
same test loads (matched by sample).  Speed-ups use the method's IPOPT time plus its per-load
inference time; "best" is the one of flat and default with the lower median IPOPT time.

4. The study "closer to the oracle" (``--study-loads`` test loads): starts mixing the predicted
   and the exact state (the test label's stored x, lam_g, lam_x) component by component, and the
   predicted primal-dual start under several IPOPT warm-start option sets.

Results go to ``benchmarks/scale_results.json`` (one entry per network and tag; rerunning a
network replaces its entry), ``benchmarks/RESULTS_scale.md`` (regenerated from all entries) and
``reports/fig_scale_time.csv`` / ``.png`` (:func:`acopfbench.reporting.scale_figure.fig_scale_time`).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import shlex
import sys
import time
from pathlib import Path

os.environ["OMP_NUM_THREADS"] = "1"

import numpy as np  # noqa: E402
import yaml  # noqa: E402
import pandas as pd  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from acopfbench.opf.start import WARM_START_OPTIONS, Start  # noqa: E402
from acopfbench.data.state import stack_state  # noqa: E402

RESULTS_JSON = ROOT / "benchmarks" / "scale_results.json"
RESULTS_MD = ROOT / "benchmarks" / "RESULTS_scale.md"
FIG_DIR = ROOT / "reports"
BASE_OVERRIDES = ["data.lagrangian_variants=[]", "data.certificate=false", "data.discovery.n_gaussian=0",
                  "data.discovery.n_uniform=0", "data.discovery.windings=[]", "tracking=none", "parallel.n_jobs=1",
                  "progress=false", "model.device=cpu"]
RUNS = {  # label -> (method overrides, with the paired baselines)
    "learned": (["method=regression_pd"], True),
    "learned_primal": (["method=regression_pd", "method.dual=false"], False),
    "oracle_primal": (["method=oracle_label", "method.dual=false"], False),
    "oracle": (["method=oracle_label"], False),
}
#: option sets of the study, on top of WARM_START_OPTIONS
OPTION_SETS = {
    "warm (mu 1e-6, push 1e-9)": {},
    "mu 1e-9": {"mu_init": 1e-9},
    "mu 1e-8": {"mu_init": 1e-8},
    "mu 1e-7, push 1e-7 (tuned)": "tuned",
    "mu 1e-5": {"mu_init": 1e-5},
    "mu 1e-4": {"mu_init": 1e-4},
    "mu 1e-6, push 1e-6": {"warm_start_bound_push": 1e-6, "warm_start_bound_frac": 1e-6,
                           "warm_start_mult_bound_push": 1e-6},
    "mu 1e-6, mult push 1e-3": {"warm_start_mult_bound_push": 1e-3},
}


def sampler_overrides(variation: float, sampler: dict | None) -> list[str]:
    """The load sampler's overrides: the paper's per-bus factor of ``variation``, or ``sampler``
    (a ``data.sampler`` mapping, e.g. PGLearn's glocal) selected by its group and its parameters."""
    if not sampler:
        return [f"data.sampler.variation={variation}"]
    sampler = dict(sampler)
    return [f"data/sampler={sampler.pop('name')}"] + [f"data.sampler.{k}={v}" for k, v in sampler.items()]


def compose(case: str, n_samples: int, variation: float, cache_dir: str, extra: list[str],
            sampler: dict | None = None):
    from hydra import compose as _compose, initialize_config_dir
    from acopfbench.app.schema import register
    register()
    ov = [f"case={case}", f"data.n_samples={n_samples}", *sampler_overrides(variation, sampler),
          f"data.cache_dir={cache_dir}", *BASE_OVERRIDES, *extra]
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return _compose("config", overrides=ov)


def summarise(df: pd.DataFrame, base: pd.DataFrame) -> dict:
    """Convergence, cost ratio, medians and the paired speed-ups of one run's instances ``df``
    against the flat/default columns of ``base`` (matched by sample)."""
    d = df.merge(base[["sample", "flat_time_s", "default_time_s", "flat_iterations", "default_iterations"]],
                 on="sample", how="left", suffixes=("", "_b")) if "flat_time_s" not in df else df
    ok = d["success"].to_numpy(bool)
    ratio = d["objective"].to_numpy(float) / d["f_global"].to_numpy(float)
    t = d["time_s"].to_numpy(float) + d["inference_time_s"].to_numpy(float)
    best = min(("flat", "default"), key=lambda b: float(np.median(d[f"{b}_time_s"])))
    tb, ib = d[f"{best}_time_s"].to_numpy(float), d[f"{best}_iterations"].to_numpy(float)
    return {"n": int(len(d)), "convergence": float(ok.mean()),
            "cost_ratio_max": float(np.max(ratio[ok])) if ok.any() else float("nan"),
            "cost_ratio_mean": float(np.mean(ratio[ok])) if ok.any() else float("nan"),
            "iter_median": float(np.median(d["iterations"])), "time_median_s": float(np.median(d["time_s"])),
            "inference_s": float(d["inference_time_s"].mean()), "best_baseline": best,
            "speedup_vs_best_median": float(np.median(tb / t)),
            "speedup_of_medians": float(np.median(tb) / np.median(t)),
            "iter_ratio_of_medians": float(np.median(ib) / max(1.0, float(np.median(d["iterations"]))))}


def baseline_summary(base: pd.DataFrame, b: str) -> dict:
    ok = base[f"{b}_success"].to_numpy(bool)
    ratio = base[f"{b}_objective"].to_numpy(float) / base["f_global"].to_numpy(float)
    return {"n": int(len(base)), "convergence": float(ok.mean()),
            "cost_ratio_max": float(np.nanmax(ratio[ok])) if ok.any() else float("nan"),
            "cost_ratio_mean": float(np.nanmean(ratio[ok])) if ok.any() else float("nan"),
            "iter_median": float(np.median(base[f"{b}_iterations"])),
            "time_median_s": float(np.median(base[f"{b}_time_s"]))}


def study(cfg, n_loads: int) -> list[dict]:
    """Component and option study on the first ``n_loads`` test loads (see the module docstring)."""
    from acopfbench.opf.acopf import ACOPF
    from acopfbench.grid.cases import load_case
    from acopfbench.learning.train_config import TrainConfig
    from acopfbench.data.trainset import training_set
    from acopfbench.bench.run_data import get_dataset
    from acopfbench.learning.methods import Context, get_method
    from acopfbench.learning.methods.regression_pd import START_PRESETS

    net = load_case(cfg.case)
    _, ds = get_dataset(cfg, net, progress=False)
    ts = training_set(ds, 0.0, seed=int(cfg.seed), test_frac=float(cfg.data.test_frac))
    nlp = ACOPF(net)
    ctx = Context(net=net, acopf=nlp, seed=int(cfg.seed), train=TrainConfig.from_cfg(cfg.model, cfg.seed))
    m = get_method("regression_pd")({"dual": True}, ctx)
    m.fit(ts.train)
    test = ts.test.iloc[:n_loads]
    pred, _ = m.predict_state(test)
    exact = stack_state(test, nlp.nx, nlp.ng_constraints, "test set")
    nx, ng = nlp.nx, nlp.ng_constraints
    parts = {"x": slice(0, nx), "lam_g": slice(nx, nx + ng), "lam_x": slice(nx + ng, None)}
    err = {k: float(np.median(np.max(np.abs(pred[:, s] - exact[:, s]), axis=1) /
                              np.maximum(1e-12, np.max(np.abs(exact[:, s]), axis=1)))) for k, s in parts.items()}
    mixes = {"predicted x, lam_g, lam_x": (), "exact x": ("x",), "exact lam_g": ("lam_g",),
             "exact lam_x": ("lam_x",), "exact lam_g, lam_x": ("lam_g", "lam_x"), "exact x, lam_g, lam_x": tuple(parts)}
    tuned = START_PRESETS["tuned"]
    cases = [(f"components: {k}", v, tuned) for k, v in mixes.items()]
    cases += [(f"options: {k}", (), tuned if o == "tuned" else {**WARM_START_OPTIONS, **o}) for k, o in OPTION_SETS.items()]
    cases += [("components: predicted, lam_x set to 0", "zero_lam_x", tuned),
              ("exact x, lam_g, lam_x; options warm", tuple(parts), dict(WARM_START_OPTIONS))]
    rows = []
    for label, exact_parts, opts in cases:
        its, ts_, ok = [], [], []
        for i, r in enumerate(test.itertuples()):
            y = pred[i].copy()
            if exact_parts == "zero_lam_x":
                y[parts["lam_x"]] = 0.0
            else:
                for p in exact_parts:
                    y[parts[p]] = exact[i, parts[p]]
            st = Start("study", np.clip(y[:nx], nlp.lbx, nlp.ubx), lam_g0=y[nx:nx + ng], lam_x0=y[nx + ng:],
                       options=dict(opts))
            res = nlp.solve(r.pd, r.qd, start=st)
            ok.append(res.success and abs(res.objective / r.f_global - 1) <= 1e-4)
            its.append(res.iterations)
            ts_.append(res.solve_time_s)
        rows.append({"start": label, "n": len(its), "converged_global": float(np.mean(ok)),
                     "iter_median": float(np.median(its)), "time_median_s": float(np.median(ts_))})
        print(json.dumps(rows[-1]), flush=True)
    rows.append({"start": "relative errors (median over loads of max |pred - exact| / max |exact|)", **err})
    return rows


def run_network(a) -> dict:
    from acopfbench.bench.experiment import run_job
    out = {"case": a.case, "n_samples": a.n_samples, "variation": a.variation, "sampler": a.sampler, "tag": a.tag,
           "runs": {}}
    tables = {}
    split = [f"data.test_frac={a.test_frac}"] if a.test_frac else []
    for label, (ov, with_base) in RUNS.items():
        if label not in a.runs:
            continue
        base = ["solver.baselines=[flat,default]"] if with_base else ["solver.baselines=[]"]
        cfg = compose(a.case, a.n_samples, a.variation, a.cache_dir, ov + base + split, a.sampler)
        t0 = time.perf_counter()
        run_dir = Path(a.run_root) / f"{Path(a.case).stem}-{a.tag}-{label}"
        done = all((run_dir / f).exists() for f in ("instances.parquet", "metrics.json", "context.json"))
        if a.reuse_runs and done:  # a finished run of the same settings (same overrides, same run folder)
            metrics = json.loads((run_dir / "metrics.json").read_text())
            context = json.loads((run_dir / "context.json").read_text())
            reused = True
        else:
            res = run_job(cfg, run_dir)
            metrics, context, reused = res.metrics, res.context, False
        tables[label] = pd.read_parquet(run_dir / "instances.parquet")
        out["runs"][label] = {"wall_s": time.perf_counter() - t0, "reused": reused,
                              "train": {k: v for k, v in metrics.items() if k.startswith("train_")}}
        out["network"] = context["case"]
        out["dataset"] = {k: context.get(k) for k in ("dataset_key", "dataset_path", "n_samples", "variation", "sampler")}
        out["dataset"]["test_loads_left_out"] = context["training_set"].get("samples_without_global")
        out["dataset"]["n_train"] = context["training_set"].get("n_train")
        out["dataset"]["build_time_s"] = metrics.get("dataset_build_time_s")
        print(f"{label}: {json.dumps(metrics.get('ipopt_iter_median'))} iterations (median)", flush=True)
    base = tables["learned"]
    out["rows"] = {"flat": baseline_summary(base, "flat"), "default": baseline_summary(base, "default")}
    for label, df in tables.items():
        out["rows"][label] = summarise(df, base)
    per_load = []
    for label, df in tables.items():
        per_load += [{"network": out["network"], "start": label, "sample": int(r.sample), "time_s": float(r.time_s),
                      "iterations": int(r.iterations), "success": bool(r.success)} for r in df.itertuples()]
    for b in ("flat", "default"):
        per_load += [{"network": out["network"], "start": b, "sample": int(s), "time_s": float(t), "iterations": int(i),
                      "success": bool(ok)} for s, t, i, ok in zip(base["sample"], base[f"{b}_time_s"],
                                                                  base[f"{b}_iterations"], base[f"{b}_success"])]
    out["per_load"] = per_load
    out["study_loads"] = a.study_loads
    if a.study_loads > 0:
        out["study"] = study(compose(a.case, a.n_samples, a.variation, a.cache_dir, ["method=regression_pd", *split], a.sampler),
                             a.study_loads)
    return out


def render(entries: list[dict]) -> str:
    lines = ["# Learned starts at scale (issue 12)\n",
             "Generated by `benchmarks/bench_scale.py` from `benchmarks/scale_results.json`. Per network: the "
             "harness's paired flat and default starts (the learned run's own baselines), the learned primal-dual "
             "start (`regression_pd`: PCA + ridge load -> x, lam_g, lam_x, `tuned` options), the learned primal "
             "point, the oracle primal and primal-dual starts, on the same test loads. Speed-up: median over loads "
             "of t_best / (t_method + inference), best = the baseline with the lower median IPOPT time. Gap to the "
             "oracle: learned / oracle primal-dual (median iterations, median IPOPT time).\n"]
    for e in entries:
        ds = e["dataset"]
        lines.append(f"\n## {e['network']} ({e['tag']})\n")
        lines.append(f"`{e['command']}` ({e['date']}, {e['cpu']}, 1-min load average {e['load_before']} before, "
                     f"{e['load_after']} after)\n")
        smp = ds.get("sampler") or {}
        draw = (f"per-bus factor U(1 - {ds['variation']}, 1 + {ds['variation']}) on Pd and Qd"
                if smp.get("kind", "uniform_per_bus") == "uniform_per_bus" else
                f"sampler {smp.get('kind')} ({', '.join(f'{k} {v}' for k, v in smp.items() if k not in ('kind', 'seed'))}); "
                f"{ds.get('test_loads_left_out') or 0} samples without a global label left out")
        lines.append(f"Dataset: {ds['n_samples']} loads, {draw}, {ds['n_train']} training and {e['rows']['flat']['n']} test loads, key "
                     f"{ds['dataset_key']}; no Lagrangian targets, no certificate, discovery from the flat start only "
                     f"(build {ds['build_time_s']:.0f} s, or 0 when read from the cache).\n")
        lines.append("| start | converged | cost ratio mean / max | median iterations | median IPOPT time [s] "
                     "| speed-up vs best (median of ratios) | iterations best / start |\n|---|---|---|---|---|---|---|")
        for label in ("flat", "default", "learned", "learned_primal", "oracle_primal", "oracle"):
            if label not in e["rows"]:
                lines.append(f"| {label} | not run | | | | | |")
                continue
            r = e["rows"][label]
            sp = f"{r['speedup_vs_best_median']:.2f}x (best: {r['best_baseline']})" if "speedup_vs_best_median" in r else "-"
            ir = f"{r['iter_ratio_of_medians']:.2f}" if "iter_ratio_of_medians" in r else "-"
            lines.append(f"| {label} | {r['convergence']:.3f} ({r['n']}) | {r['cost_ratio_mean']:.7f} / "
                         f"{r['cost_ratio_max']:.7f} | {r['iter_median']:g} | {r['time_median_s']:.3f} | {sp} | {ir} |")
        le, orc = e["rows"]["learned"], e["rows"].get("oracle")
        if orc is None:
            lines.append(f"\nGap to the oracle: not measured (the oracle run was not made); learned inference "
                         f"{1e3 * le['inference_s']:.2f} ms per load.\n")
        else:
            lines.append(f"\nGap to the oracle (primal-dual, the suite's warm-start options): learned {le['iter_median']:g} "
                         f"vs oracle {orc['iter_median']:g} median iterations, {le['time_median_s']:.3f} s vs "
                         f"{orc['time_median_s']:.3f} s median IPOPT time (x{le['time_median_s'] / orc['time_median_s']:.2f}); "
                         f"learned inference {1e3 * le['inference_s']:.2f} ms per load.\n")
        if e.get("study"):
            lines.append("Closer to the oracle (first test loads; converged = reached the label's cost within 1e-4):\n")
            lines.append("| start | loads | converged | median iterations | median IPOPT time [s] |\n|---|---|---|---|---|")
            for r in e["study"]:
                if "iter_median" in r:
                    lines.append(f"| {r['start']} | {r['n']} | {r['converged_global']:.2f} | {r['iter_median']:g} "
                                 f"| {r['time_median_s']:.3f} |")
            err = [r for r in e["study"] if "x" in r and "iter_median" not in r]
            if err:
                lines.append(f"\nPrediction errors ({err[0]['start']}): x {err[0]['x']:.2e}, lam_g {err[0]['lam_g']:.2e}, "
                             f"lam_x {err[0]['lam_x']:.2e}.\n")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", help="MATPOWER file of the network (required unless --render-only)")
    ap.add_argument("--runs", nargs="+", default=list(RUNS), choices=list(RUNS),
                    help="the harness runs to make (learned is required: its paired baselines serve the others)")
    ap.add_argument("--reuse-runs", action="store_true",
                    help="read a harness run whose folder under --run-root already holds its results instead of repeating it")
    ap.add_argument("--render-only", action="store_true", help="rewrite RESULTS_scale.md and the figure from the JSON")
    ap.add_argument("--n-samples", type=int, default=400)
    ap.add_argument("--variation", type=float, default=0.01)
    ap.add_argument("--sampler", type=yaml.safe_load, default=None,
                    help="data.sampler as YAML, e.g. '{name: glocal, l: 0.8, u: 1.2, sigma: 0.15, noise: lognormal}' "
                         "(default: the paper's per-bus factor of --variation)")
    ap.add_argument("--test-frac", type=float, default=None, help="data.test_frac (default: the config's)")
    ap.add_argument("--study-loads", type=int, default=20)
    ap.add_argument("--tag", default="pm1pct")
    ap.add_argument("--fig-tag", default="pm1pct", help="the tag whose entries the figure shows")
    ap.add_argument("--cache-dir", default=str(ROOT / "runs" / "datasets"))
    ap.add_argument("--run-root", default=str(ROOT / "runs" / "bench_scale"))
    a = ap.parse_args(argv)
    from acopfbench.tracking.provenance import cpu_model
    entries = json.loads(RESULTS_JSON.read_text()) if RESULTS_JSON.exists() else []
    if a.render_only:
        RESULTS_MD.write_text(render(entries))
        _figure(entries, a.fig_tag)
        return 0
    if not a.case:
        ap.error("--case is required")
    load0 = open("/proc/loadavg").read().split()[0]
    e = run_network(a)
    e.update(command="OMP_NUM_THREADS=1 nice -n 10 python benchmarks/bench_scale.py " + shlex.join(sys.argv[1:]),
             date=f"{_dt.datetime.now(_dt.timezone.utc):%Y-%m-%d %H:%M} UTC", cpu=cpu_model(), load_before=load0,
             load_after=open("/proc/loadavg").read().split()[0])
    entries = [x for x in entries if not (x["network"] == e["network"] and x["tag"] == e["tag"])] + [e]
    RESULTS_JSON.write_text(json.dumps([{k: v for k, v in x.items()} for x in entries], indent=1, default=float))
    RESULTS_MD.write_text(render(entries))
    _figure(entries, a.fig_tag)
    print(render([e]))
    return 0


def _figure(entries: list[dict], tag: str) -> None:
    from acopfbench.reporting.scale_figure import fig_scale_time
    rows = [r for x in entries for r in x["per_load"] if x["tag"] == tag]
    if rows:
        fig_scale_time(pd.DataFrame(rows), FIG_DIR)


if __name__ == "__main__":
    raise SystemExit(main())
