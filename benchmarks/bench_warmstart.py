"""Benchmark: what a start close to the optimum buys IPOPT, and with which options (issue 4, item 5).

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_warmstart.py [--case 39] [--n 20]

For ``n`` loads sampled +-1 % per bus the exact optimum is computed first (not timed), then the
ACOPF is solved again from: the flat start; the exact primal point with IPOPT's default options;
the exact primal point with the near-optimum options (NEAR_START_OPTIONS: small mu_init,
bound_push, bound_frac); the exact primal-dual point with warm_start_init_point
(WARM_START_OPTIONS); and the partial-Lagrangian minimiser at the exact multipliers (default and
near options).  Reports median IPOPT iterations and time and the time ratio to flat.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ["OMP_NUM_THREADS"] = "1"

import numpy as np  # noqa: E402

from acopfbench.opf.acopf import ACOPF  # noqa: E402
from acopfbench.opf.start import NEAR_START_OPTIONS, primal_start, warm_start  # noqa: E402
from acopfbench.grid.cases import case_defaults, load_case  # noqa: E402
from acopfbench.data.labelling import sample_loads  # noqa: E402
from acopfbench.opf.lagrangian import make_lagrangian  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default="39")
    ap.add_argument("--n", type=int, default=20)
    args = ap.parse_args()
    net = load_case(args.case)
    nlp = ACOPF(net)
    lag = make_lagrangian(net, "faithful")
    pds, qds = sample_loads(net, np.arange(args.n), case_defaults(net.name).get("variation", 0.01), 0)
    rows: dict[str, list] = {}
    for k in range(args.n):
        exact = nlp.solve(pds[k], qds[k], start="flat")
        if not exact.success:
            continue
        lr = lag.solve(exact.lam_p, exact.lam_q, pds[k], qds[k])
        starts = {
            "flat, default options": ("flat", None),
            "exact primal, default options": (primal_start(nlp, exact.vm, exact.va, exact.pg, exact.qg), None),
            "exact primal, near options": (primal_start(nlp, exact.vm, exact.va, exact.pg, exact.qg,
                                                        options=NEAR_START_OPTIONS), None),
            "exact primal-dual, warm_start_init_point": (warm_start(exact), None),
            "Lagrangian minimiser at exact multipliers, default": (
                primal_start(nlp, lr.vm, lr.va, pd=pds[k], qd=qds[k]), None),
            "Lagrangian minimiser at exact multipliers, near options": (
                primal_start(nlp, lr.vm, lr.va, pd=pds[k], qd=qds[k], options=NEAR_START_OPTIONS), None),
        }
        for name, (st, opts) in starts.items():
            r = nlp.solve(pds[k], qds[k], start=st, options=opts)
            same = r.success and abs(r.objective - exact.objective) <= 1e-6 * exact.objective
            rows.setdefault(name, []).append((r.iterations, r.solve_time_s, same))
    flat_t = np.median([t for _, t, _ in rows["flat, default options"]])
    lines = [f"Machine: {os.cpu_count()} cores; {time.strftime('%Y-%m-%d')}; "
             f"`OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_warmstart.py --case {args.case} --n {args.n}`"
             f" ({net.name}, {len(rows['flat, default options'])} loads).", "",
             "| start | IPOPT iterations (median) | IPOPT time median [ms] | time / flat | reaches the optimum |",
             "|---|---|---|---|---|"]
    for name, v in rows.items():
        it = np.median([a for a, _, _ in v])
        t = np.median([b for _, b, _ in v])
        ok = sum(c for _, _, c in v)
        lines.append(f"| {name} | {it:.0f} | {1e3 * t:.2f} | {t / flat_t:.2f} | {ok}/{len(v)} |")
    text = "\n".join(lines) + "\n"
    print(text)
    Path(__file__).with_name(f"RESULTS_warmstart_{net.name}.md").write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
