"""Benchmark: labelled-dataset generation speed and memory (issue 3).

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_dataset.py [--cases 22 118] [--n N] [--jobs 2]

Builds each network's default dataset (the paper's sizes: 4000 loads for 22-bus, 1900 for 118-bus;
all branches found at nominal, Lagrangian targets for the default variants, SOC certificate) into
a fresh cache directory, and reports wall time, loads per second, and the peak resident memory of
the whole process tree (parent and worker processes, sampled every 0.2 s).  Prints a markdown
table and appends it to benchmarks/RESULTS_dataset.md with the machine and the command.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ["OMP_NUM_THREADS"] = "1"

import psutil  # noqa: E402

from acopfbench.cases import case_defaults, load_case  # noqa: E402
from acopfbench.provenance import cpu_model  # noqa: E402
from acopfbench.config import DataConfig  # noqa: E402
from acopfbench.dataset import DatasetSpec, build_dataset  # noqa: E402


class PeakRSS(threading.Thread):
    def __init__(self):
        super().__init__(daemon=True)
        self.peak = 0
        self.stop = False

    def run(self):
        me = psutil.Process()
        while not self.stop:
            try:
                procs = [me] + me.children(recursive=True)
                self.peak = max(self.peak, sum(p.memory_info().rss for p in procs if p.is_running()))
            except psutil.Error:
                pass
            time.sleep(0.2)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", nargs="+", default=["22", "118"])
    ap.add_argument("--n", type=int, default=None, help="samples (default: the paper's size per case)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count())
    ap.add_argument("--keep", default=None, help="cache dir to use and keep (default: a fresh temp dir)")
    args = ap.parse_args()
    rows = []
    dc = DataConfig()
    for case in args.cases:
        net = load_case(case)
        defaults = case_defaults(net.name)  # conf/config.yaml's case_defaults
        n = args.n or defaults.get("n_samples", 1000)
        spec = DatasetSpec(net=net, n_samples=n, variation=defaults.get("variation", 0.01),
                           lagrangian_variants=tuple(dc.lagrangian_variants), certificate=True)
        cache = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="acopfbench-bench-"))
        mon = PeakRSS()
        mon.start()
        t0 = time.perf_counter()
        ds = build_dataset(spec, cache_dir=cache, n_jobs=args.jobs, progress=sys.stderr.isatty())
        wall = time.perf_counter() - t0
        mon.stop = True
        mon.join()
        s = ds.summary()
        rows.append({"case": net.name, "loads": n, "branches": s["n_branches"], "wall_s": wall,
                     "loads_per_s": n / wall, "peak_rss_mb": mon.peak / 2**20,
                     "all_branches": s["samples_with_all_branches"], "certified": s.get("certified_share"),
                     "variants": ",".join(spec.lagrangian_variants)})
        print(rows[-1], flush=True)
        if not args.keep:
            shutil.rmtree(cache, ignore_errors=True)
    head = ("| case | loads | branches | wall time [s] | loads/s | peak RSS, all processes [MB] | "
            "loads with all branches | certified share | Lagrangian variants |\n|---|---|---|---|---|---|---|---|---|")
    body = "\n".join(f"| {r['case']} | {r['loads']} | {r['branches']} | {r['wall_s']:.0f} | {r['loads_per_s']:.1f} | "
                     f"{r['peak_rss_mb']:.0f} | {r['all_branches']} | {r['certified']:.3f} | {r['variants']} |"
                     for r in rows)
    meta = (f"Machine: {os.cpu_count()} cores ({cpu_model()}), {psutil.virtual_memory().total / 2**30:.0f} GiB; "
            f"{time.strftime('%Y-%m-%d')}; `OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_dataset.py "
            f"{' '.join(sys.argv[1:])}`, {args.jobs} worker processes.")
    text = f"\n{meta}\n\n{head}\n{body}\n"
    print(text)
    with open(Path(__file__).with_name("RESULTS_dataset.md"), "a") as f:
        f.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
