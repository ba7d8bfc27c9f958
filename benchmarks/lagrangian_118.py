"""Why the faithful partial Lagrangian misleads IPOPT on case118mod, and what each repair does.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/lagrangian_118.py [--n 40] [--case 118]

For ``n`` loads sampled +-0.5 % per bus (the dataset's sampler, seed 0) and for each solution
branch found at nominal load (continued to the load), the partial Lagrangian (eq. 2) is minimised
at that solution's *exact* multipliers for every variant of :data:`acopfbench.opf.lagrangian.VARIANTS`,
and IPOPT is started on the ACOPF from the minimiser (pg, qg completed by power flow).  Reported:
the Lagrangian's status, iterations and time; the geometry of its minimiser (largest |va|, largest
branch angle difference |va_f - va_t|, number of fundamental cycles with a non-zero winding
number); and where the ACOPF then goes (global, another local optimum, or failure), with its
iterations.  Prints a markdown table and writes it to benchmarks/RESULTS_lagrangian_118.md.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import Counter
from pathlib import Path

os.environ["OMP_NUM_THREADS"] = "1"

import numpy as np  # noqa: E402

from acopfbench.opf.acopf import ACOPF  # noqa: E402
from acopfbench.opf.start import primal_start, warm_start  # noqa: E402
from acopfbench.grid.cases import case_defaults, load_case  # noqa: E402
from acopfbench.data.labelling import sample_loads  # noqa: E402
from acopfbench.discovery.search import discover  # noqa: E402
from acopfbench.discovery.cycles import fundamental_cycles  # noqa: E402
from acopfbench.opf.lagrangian import VARIANTS, make_lagrangian  # noqa: E402


def winding_count(va, cycles) -> int:
    n = 0
    for c in cycles:
        d = np.angle(np.exp(1j * (va[c] - va[np.roll(c, -1)])))
        n += int(round(d.sum() / (2 * np.pi)) != 0)
    return n


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default="118")
    ap.add_argument("--n", type=int, default=40)
    args = ap.parse_args()
    net = load_case(args.case)
    nlp = ACOPF(net)
    cycles = fundamental_cycles(net)
    disc = discover(net)
    branches = [o.result for o in disc.optima]
    lags = {v: make_lagrangian(net, v) for v in VARIANTS}
    pds, qds = sample_loads(net, np.arange(args.n), case_defaults(net.name).get("variation", 0.01), 0)
    stats: dict = {}
    t0 = time.perf_counter()
    for k in range(args.n):
        sols = [nlp.solve(pds[k], qds[k], start=warm_start(b)) for b in branches]
        if not all(s.success for s in sols):
            continue
        fg = min(s.objective for s in sols)
        for bi, sol in enumerate(sols):
            for v, lag in lags.items():
                lr = lag.solve(sol.lam_p, sol.lam_q, pds[k], qds[k])
                d = stats.setdefault((bi, v), {"status": Counter(), "it": [], "t": [], "maxva": [], "maxdth": [],
                                               "wind": [], "outcome": Counter(), "acopf_it": []})
                d["status"][lr.status] += 1
                d["it"].append(lr.iterations)
                d["t"].append(lr.solve_time_s)
                d["maxva"].append(np.abs(lr.va).max())
                d["maxdth"].append(np.abs(np.angle(np.exp(1j * (lr.va[net.f_bus] - lr.va[net.t_bus])))).max())
                d["wind"].append(winding_count(lr.va, cycles))
                r = nlp.solve(pds[k], qds[k], start=primal_start(nlp, lr.vm, lr.va, pd=pds[k], qd=qds[k]))
                if not r.success:
                    d["outcome"]["failed: " + r.status] += 1
                elif r.objective <= fg * (1 + 1e-4):
                    d["outcome"]["global"] += 1
                else:
                    d["outcome"][f"local {r.objective / fg:.3f}"] += 1
                d["acopf_it"].append(r.iterations)
        print(f"load {k + 1}/{args.n} done ({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    sol_ang = {bi: np.abs(np.angle(np.exp(1j * (b.va[net.f_bus] - b.va[net.t_bus])))).max() for bi, b in enumerate(branches)}
    lines = [f"Machine: {os.cpu_count()} cores; {time.strftime('%Y-%m-%d')}; "
             f"`OMP_NUM_THREADS=1 .venv/bin/python benchmarks/lagrangian_118.py --case {args.case} --n {args.n}`.",
             "Branches at nominal: " + ", ".join(f"{b.objective:.2f} (max |va| {np.abs(b.va).max():.2f}, "
                                                    f"max branch |dtheta| {sol_ang[i]:.2f} rad)"
                                                    for i, b in enumerate(branches)), "",
             "| multipliers of | variant | Lagrangian converged | iters (median) | time median [s] | max abs(va) median | "
             "max branch abs(dtheta) median [rad] | share with abs(dtheta) > pi/2 | share winding | ACOPF from minimiser | ACOPF iters (median) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for (bi, v), d in sorted(stats.items()):
        n = len(d["it"])
        conv = d["status"].get("Solve_Succeeded", 0) + d["status"].get("Solved_To_Acceptable_Level", 0)
        outc = ", ".join(f"{k} {c}/{n}" for k, c in d["outcome"].most_common())
        lines.append(f"| {'global' if bi == 0 else f'local {bi}'} ({branches[bi].objective:.0f}) | {v} | {conv}/{n} | "
                     f"{np.median(d['it']):.0f} | {np.median(d['t']):.3f} | {np.median(d['maxva']):.2f} | "
                     f"{np.median(d['maxdth']):.2f} | {np.mean(np.array(d['maxdth']) > np.pi / 2):.2f} | "
                     f"{np.mean(np.array(d['wind']) > 0):.2f} | {outc} | {np.median(d['acopf_it']):.0f} |")
    text = "\n".join(lines) + "\n"
    print(text)
    Path(__file__).with_name(f"RESULTS_lagrangian_{net.name}.md").write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
