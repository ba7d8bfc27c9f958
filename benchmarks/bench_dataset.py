"""Benchmark: labelled-dataset generation speed and memory (issue 3).

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_dataset.py [--cases 22 118] [--n N] [--jobs 2]
        [--certificate soc|sdp|false|true]

Builds each network's default dataset (the paper's sizes: 4000 loads for 22-bus, 1900 for 118-bus;
all branches found at nominal, Lagrangian targets for the default variants minimised as the
case's ``data.lagrangian_solve`` (``--lagrangian-solve`` overrides it: continuation on 118-bus, else flat), the default
certificate ``data.certificate``: the rigorous SOC bound) into a fresh cache directory, and reports
wall time, loads per second, and the peak resident memory of the whole process tree (parent and
worker processes, sampled every 0.2 s), the CPU seconds of that tree (user + system; on a
machine shared with other jobs, CPU seconds / cores estimates the wall time alone), and the profile of the build: the solver seconds summed
over all workers per phase (ACOPF labels, certificate solve + proof, partial-Lagrangian targets),
the Lagrangian's median iterations, and the discovery's wall time (its starts and escalation rounds) apart from the
rest of the build.  Prints a markdown table and appends it to
benchmarks/RESULTS_dataset.md with the machine, the command and the 1-minute load average.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ["OMP_NUM_THREADS"] = "1"

import psutil  # noqa: E402

from acopfbench.grid.cases import case_defaults, load_case  # noqa: E402
from acopfbench.tracking.provenance import cpu_model  # noqa: E402
from acopfbench.app.schema import DataConfig  # noqa: E402
from acopfbench.data.dataset import build_dataset  # noqa: E402
from acopfbench.data.spec import DatasetSpec  # noqa: E402


class PeakRSS(threading.Thread):
    def __init__(self):
        super().__init__(daemon=True)
        self.peak = 0
        self.stop = False
        self.cpu: dict[int, float] = {}  # user + system CPU seconds per process of the tree (last seen)

    def run(self):
        me = psutil.Process()
        while not self.stop:
            try:
                procs = [me] + me.children(recursive=True)
                self.peak = max(self.peak, sum(p.memory_info().rss for p in procs if p.is_running()))
                for p in procs:
                    t = p.cpu_times()
                    self.cpu[p.pid] = t.user + t.system
            except psutil.Error:
                pass
            time.sleep(0.2)


def compare_joint(ds, net, k: int) -> None:
    """The split solve's stored faithful targets against the joint solve's (the solve before the
    split) on ``k`` rows per branch: largest target differences and L_mu of both (lower is the
    better minimiser); appended to RESULTS_dataset.md."""
    import numpy as np

    from acopfbench.opf.lagrangian import PartialLagrangian

    joint = PartialLagrangian(net, split=False)
    sol = ds.solutions[ds.solutions.status == "ok"]
    loads = ds.samples.set_index("sample")
    lines = []
    for b in sorted(sol.branch.unique()):
        rows = sol[sol.branch == b].head(k)
        d = {f: 0.0 for f in ("va", "vm", "pg", "qg")}
        dl, n_same, n_lower, n_higher, n_joint_fail, it_j = [], 0, 0, 0, 0, []
        for r in rows.itertuples():
            pd_, qd_ = loads.at[r.sample, "pd"], loads.at[r.sample, "qd"]
            p = joint.params(pd_, qd_, r.lam_p, r.lam_q)
            lj = joint.solve(r.lam_p, r.lam_q, pd_, qd_)
            it_j.append(lj.iterations)
            xs = joint.pack(r.lag_faithful_va, r.lag_faithful_vm, r.lag_faithful_pg, r.lag_faithful_qg)
            ls = float(joint._value_fn(xs, p))
            if not lj.success:
                n_joint_fail += 1
                continue
            for f in d:
                d[f] = max(d[f], float(np.max(np.abs(getattr(lj, f) - getattr(r, f"lag_faithful_{f}")))))
            diff = ls - lj.value
            dl.append(diff)
            tol = 1e-6 * max(1.0, abs(lj.value))
            n_same += abs(diff) <= tol
            n_lower += diff < -tol
            n_higher += diff > tol
        lines.append(f"| {net.name} | {b} | {len(rows)} | {n_joint_fail} | {np.median(it_j):.0f} | "
                     f"{d['va']:.2e} | {d['vm']:.2e} | {d['pg']:.2e} | {d['qg']:.2e} | {n_same} | {n_lower} | {n_higher} | "
                     f"{min(dl) if dl else float('nan'):+.4g} / {max(dl) if dl else float('nan'):+.4g} |")
    text = ("\nStored faithful targets against the joint flat-start solve's, the first rows per branch of the dataset in the next table"
            " (\"split\" below: the stored ones):\n\n"
            "| case | branch | rows | joint failed | joint iters (median) | max abs d va | d vm | d pg | d qg | "
            "same L (1e-6 rel) | split L lower | split L higher | L split - L joint, min / max |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n" + "\n".join(lines) + "\n")
    print(text, flush=True)
    with open(Path(__file__).with_name("RESULTS_dataset.md"), "a") as f:
        f.write(text)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", nargs="+", default=["22", "118"])
    ap.add_argument("--n", type=int, default=None, help="samples (default: the paper's size per case)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count())
    ap.add_argument("--certificate", default=None, help="data.certificate (default: DataConfig's)")
    ap.add_argument("--compare-joint", type=int, default=0,
                    help="re-solve K stored targets per branch with the joint solve (split=False) and compare")
    ap.add_argument("--lagrangian-solve", default=None, choices=("flat", "continuation"),
                    help="data.lagrangian_solve (default: the case's, conf/config.yaml's case_defaults)")
    ap.add_argument("--keep", default=None, help="cache dir to use and keep (default: a fresh temp dir)")
    ap.add_argument("--sampler", default=None,
                    help="a load sampler as YAML/JSON, e.g. '{name: glocal, l: 0.8, u: 1.2, sigma: 0.15}' (default: "
                         "the paper's uniform_per_bus at the case's variation)")
    ap.add_argument("--random-starts", type=int, default=None,
                    help="data.random_starts (default: as a run, none for the paper's sampler, 2 for a wide one)")
    ap.add_argument("--discovery", default=None,
                    help="data.discovery overrides as YAML/JSON, e.g. '{n_gaussian: 0, n_uniform: 0, windings: [], "
                         "escalate_below: -1}' (the flat start only, for networks of thousands of buses)")
    ap.add_argument("--variants", default=None,
                    help="data.lagrangian_variants as YAML, e.g. '[]' (none; default: DataConfig's)")
    ap.add_argument("--shard-size", type=int, default=None,
                    help="data.shard_size (default 100): smaller shards lose less to an interruption (--keep resumes)")
    ap.add_argument("--backend", default="loky", choices=("loky", "dask"),
                    help="parallel.backend: loky's local processes or a Dask cluster (a local one of --jobs "
                         "worker processes unless --scheduler-address names one)")
    ap.add_argument("--scheduler-address", default=None, help="parallel.scheduler_address, e.g. tcp://host:8786")
    ap.add_argument("--probe", action="store_true", help="print the table only, append nothing to RESULTS_dataset.md")
    args = ap.parse_args()
    rows = []
    dc = DataConfig()
    for case in args.cases:
        net = load_case(case)
        defaults = case_defaults(net.name)  # conf/config.yaml's case_defaults
        n = args.n or defaults.get("n_samples", 1000)
        sampler, k = None, args.random_starts
        if args.sampler:
            import yaml

            from acopfbench.bench.run_data import WIDE_RANDOM_STARTS
            from acopfbench.data.loadability import resolve
            from acopfbench.data.samplers import UniformPerBus, make_sampler
            sampler, solved = resolve(make_sampler(yaml.safe_load(args.sampler)), net)
            if solved:
                print(f"u* = {solved['u_star']:.6g} ({len(solved['trials'])} ACOPF trials)", flush=True)
            k = k if k is not None else (None if isinstance(sampler, UniformPerBus) else WIDE_RANDOM_STARTS)
        import yaml

        from acopfbench.discovery.settings import DiscoverySettings
        disc_settings = DiscoverySettings.from_dict(yaml.safe_load(args.discovery) if args.discovery else {})
        variants = yaml.safe_load(args.variants) if args.variants is not None else dc.lagrangian_variants
        spec = DatasetSpec(net=net, n_samples=n, variation=defaults.get("variation", 0.01),
                           lagrangian_variants=tuple(variants or ()), discovery=disc_settings.as_dict(),
                           certificate=dc.certificate if args.certificate is None else args.certificate,
                           lagrangian_solve=args.lagrangian_solve or defaults.get("lagrangian_solve", "flat"),
                           sampler=sampler, random_starts=k,
                           **({"shard_size": args.shard_size} if args.shard_size else {}))
        cache = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="acopfbench-bench-"))
        load_before = os.getloadavg()[0]
        mon = PeakRSS()
        mon.start()
        t0 = time.perf_counter()
        ds = build_dataset(spec, cache_dir=cache, n_jobs=args.jobs, progress=sys.stderr.isatty(),
                           backend=args.backend, scheduler_address=args.scheduler_address)
        wall = time.perf_counter() - t0
        mon.stop = True
        mon.join()
        t = psutil.Process().cpu_times()
        mon.cpu[os.getpid()] = t.user + t.system
        s = ds.summary()
        disc = json.loads((Path(ds.path) / "branches.json").read_text())  # the discovery's own record
        sol, smp = ds.solutions, ds.samples
        lag_t = sum(float(sol[c].sum()) for c in sol if c.startswith("lag_") and c.endswith("_time_s"))
        lag_it = [float(sol.loc[sol[c] >= 0, c].median()) for c in sol
                  if c.startswith("lag_") and c.endswith("_iterations")]
        rows.append({"cpu_s": sum(mon.cpu.values()), "acopf_cpu_s": float(sol.solve_time_s.sum()),
                     "cert_cpu_s": float(smp.cert_time_s.sum()) if "cert_time_s" in smp else 0.0,
                     "lag_cpu_s": lag_t, "lag_iters_median": lag_it[0] if lag_it else float("nan"),
                     "cert": str(spec.certificate), "gap_max": s.get("gap_max", float("nan")),
                     "case": net.name, "loads": n, "branches": s["n_branches"], "wall_s": wall,
                     "loads_per_s": n / wall, "peak_rss_mb": mon.peak / 2**20,
                     "all_branches": s["samples_with_all_branches"], "certified": s.get("certified_share"),
                     "variants": (",".join(spec.lagrangian_variants) + f" ({spec.lagrangian_solve})"
                                  if spec.lagrangian_variants else "none"),
                     "disc_s": float(disc.get("time_s", float("nan"))), "disc_starts": disc.get("starts"),
                     "disc_rounds": disc.get("rounds"), "load_before": load_before,
                     "sampler": spec.load_sampler.name, "random_starts": spec.random_starts,
                     "multi_share": float((smp.n_ok >= 2).mean()),
                     "infeasible_share": float((smp["status"] == "infeasible").mean()) if "status" in smp else 0.0,
                     "failed_share": float((smp["status"] == "failed").mean()) if "status" in smp
                     else float((smp.global_branch < 0).mean())})
        print(rows[-1], flush=True)
        if args.compare_joint:
            compare_joint(ds, net, args.compare_joint)
        if not args.keep:
            shutil.rmtree(cache, ignore_errors=True)
    head = ("| case | loads | branches | wall time [s] | loads/s | peak RSS, all processes [MB] | "
            "CPU s, all processes | loads with all branches | certificate | certified share | max gap | Lagrangian variants | "
            "solver s: ACOPF / certificate / Lagrangian | Lagrangian iters (median) | "
            "discovery: wall s, starts, rounds | after discovery: wall s | load avg before | sampler (random starts) | "
            "share with 2+ optima | share infeasible / failed |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")

    def iters(v):
        return "-" if v != v else f"{v:.0f}"  # no Lagrangian targets: no median

    body = "\n".join(f"| {r['case']} | {r['loads']} | {r['branches']} | {r['wall_s']:.0f} | {r['loads_per_s']:.1f} | "
                     f"{r['peak_rss_mb']:.0f} | {r['cpu_s']:.0f} | {r['all_branches']} | {r['cert']} | "
                     f"{r['certified'] if r['certified'] is not None else float('nan'):.3f} | "
                     f"{r['gap_max']:.2e} | {r['variants']} | {r['acopf_cpu_s']:.0f} / {r['cert_cpu_s']:.0f} / "
                     f"{r['lag_cpu_s']:.0f} | {iters(r['lag_iters_median'])} | "
                     f"{r['disc_s']:.0f}, {r['disc_starts']}, {r['disc_rounds']} | {r['wall_s'] - r['disc_s']:.0f} | "
                     f"{r['load_before']:.1f} | {r['sampler']} ({r['random_starts']}) | {r['multi_share']:.3f} | "
                     f"{r['infeasible_share']:.3f} / {r['failed_share']:.3f} |"
                     for r in rows)
    meta = (f"Machine: {os.cpu_count()} cores ({cpu_model()}), {psutil.virtual_memory().total / 2**30:.0f} GiB; "
            f"{time.strftime('%Y-%m-%d')}; `OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_dataset.py "
            f"{' '.join(sys.argv[1:])}`, {args.jobs} worker processes ({args.backend}); 1-minute load average at the end "
            f"{os.getloadavg()[0]:.1f} (the machine is shared: wall times under load).")
    text = f"\n{meta}\n\n{head}\n{body}\n"
    print(text)
    if args.probe:
        return 0
    with open(Path(__file__).with_name("RESULTS_dataset.md"), "a") as f:
        f.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
