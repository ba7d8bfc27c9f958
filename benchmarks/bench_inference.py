"""Benchmark: neural-network inference time of Algorithm 1 (NN1 then NN2), single load and batched.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_inference.py [--case 118]

The two networks have the run's default architecture (2 hidden layers of 256, ReLU) and the
case's input and output sizes; they are fitted for a few epochs on random data (inference time
does not depend on the weights).  Single-load latency: median of 2000 calls of the whole
prediction step (standardise, NN1, NN2, un-standardise) on one load.  Batched throughput: loads per
second for one call on 100 000 loads.  CPU, torch's default thread count unless --threads is given.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one IPOPT thread (importing acopfbench sets nothing: core/threads.py)

import numpy as np  # noqa: E402
import torch  # noqa: E402

from acopfbench.grid.cases import load_case  # noqa: E402
from acopfbench.learning.models import MLPRegressor, TrainConfig  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default="118")
    ap.add_argument("--threads", type=int, default=None)
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    net = load_case(args.case)
    nb = net.n_bus
    rng = np.random.default_rng(0)
    cfg = TrainConfig(max_epochs=2, device="cpu")
    x = rng.normal(size=(512, 2 * nb))
    nn1 = MLPRegressor(cfg)
    nn1.fit(x, rng.normal(size=(512, 2 * nb)))
    nn2 = MLPRegressor(cfg)
    nn2.fit(np.hstack([x, x]), rng.normal(size=(512, 2 * nb)))

    from acopfbench.learning.methods.base import Context
    from acopfbench.learning.methods.lagrangian import LagrangianMethod
    alg1 = LagrangianMethod({}, Context(net=net, acopf=None))
    alg1.models = {"nn1": nn1, "nn2": nn2}

    def predict(xx):  # exactly Algorithm 1's prediction step (LagrangianMethod.predict_voltages)
        return alg1.predict_voltages(xx)

    one = x[:1]
    for _ in range(50):
        predict(one)
    ts = []
    for _ in range(2000):
        t0 = time.perf_counter()
        predict(one)
        ts.append(time.perf_counter() - t0)
    big = rng.normal(size=(100_000, 2 * nb))
    predict(big[:1000])
    t0 = time.perf_counter()
    predict(big)
    tb = time.perf_counter() - t0
    text = (f"Machine: {os.cpu_count()} cores, torch {torch.__version__}, {torch.get_num_threads()} threads; "
            f"{time.strftime('%Y-%m-%d')}; `.venv/bin/python benchmarks/bench_inference.py {' '.join(sys.argv[1:])}`\n\n"
            f"| case | inputs | outputs | single load, median [ms] | single load, p95 [ms] | batched 100k loads [s] | "
            f"loads/s batched |\n|---|---|---|---|---|---|---|\n"
            f"| {net.name} | {2 * nb} | {2 * nb} | {1e3 * np.median(ts):.3f} | {1e3 * np.percentile(ts, 95):.3f} | "
            f"{tb:.2f} | {1e5 / tb:,.0f} |\n")
    print(text)
    with open(Path(__file__).with_name("RESULTS_inference.md"), "a") as f:
        f.write("\n" + text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
