"""Benchmark: what one faithful partial-Lagrangian solve costs, per network and solve method (issue 12).

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_lagrangian_scale.py \
        [--cases 118 ../shared/cases/pglib-large/pglib_opf_case1354_pegase.m] [--n 4] [--cap 120]

Per network: the ACOPF from the flat start at nominal load (the multipliers' source), then at
those multipliers (``n = 0``) or at ``n`` sampled loads of the global branch (the dataset's
sampler, the ACOPF continued from the nominal optimum) the faithful L_mu (eq. 2) minimised by

* ``joint``: one IPOPT problem over (va, vm, pg, qg) from the flat start (the solve before the split);
* ``split``: the default, :class:`acopfbench.opf.lagrangian.PartialLagrangian` with ``split=True``
  (voltage part and generator part, each its own IPOPT problem, from the same flat start);
* ``split_warm``: the voltage part started at the ACOPF optimum itself, with its line-limit and
  bound multipliers and IPOPT's warm-start options (at exact multipliers the optimum is a
  stationary point of L_mu), the generator part as in ``split``.

Each solve is capped at ``--cap`` seconds of IPOPT wall time (``max_wall_time``) and at 3000
iterations.  Reported: IPOPT status, iterations, IPOPT time, L_mu at the returned point against
the ACOPF objective f* (at exact multipliers L_mu(x*) = f*, so a minimiser has L <= f* unless it
is a worse local minimiser), and the largest angle change from x*.  Prints a markdown table and
appends it with the machine, the command and the 1-minute load average to
benchmarks/RESULTS_lagrangian_scale.md.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ["OMP_NUM_THREADS"] = "1"

import numpy as np  # noqa: E402

from acopfbench.opf.acopf import ACOPF  # noqa: E402
from acopfbench.opf.start import warm_start  # noqa: E402
from acopfbench.grid.cases import case_defaults, load_case  # noqa: E402
from acopfbench.data.labelling import sample_loads  # noqa: E402
from acopfbench.opf.lagrangian import PartialLagrangian  # noqa: E402
from acopfbench.tracking.provenance import cpu_model  # noqa: E402
from acopfbench.opf.start import WARM_START_OPTIONS  # noqa: E402


def split_warm(lag: PartialLagrangian, r, opts: dict):
    """The voltage part from the ACOPF optimum ``r`` with its multipliers, the generator part from
    the flat start: (status, iterations, IPOPT time, x)."""
    nb, nl = lag.nb, lag.n_lim
    mu = np.r_[r.lam_p, r.lam_q]
    iv, ig = lag.i_v, lag.i_g
    x_star = lag.pack(r.va, r.vm, r.pg, r.qg)
    lam_g0 = np.r_[r.lam_g[2 * nb:2 * nb + 2 * nl], r.lam_g[2 * nb + 2 * nl:][:len(lag.ang_rows)]]
    v = lag.v_part
    ov = v.run(v.solver({**opts, **WARM_START_OPTIONS}), x0=x_star[iv], lam_x0=r.lam_x[iv], lam_g0=lam_g0, p=mu,
               lbx=lag.lbx[iv], ubx=lag.ubx[iv], lbg=lag.lbg, ubg=lag.ubg)
    g = lag.g_part
    x0 = lag.fixed_start().x0
    og = g.run(g.solver(opts), x0=x0[ig], p=mu, lbx=lag.lbx[ig], ubx=lag.ubx[ig])
    x = np.empty(lag.nx)
    x[iv], x[ig] = ov.x, og.x
    status = ov.status if og.converged else f"generators_{og.status}"
    return status, ov.iterations + og.iterations, ov.solve_time_s + og.solve_time_s, x


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", nargs="+", default=["118", "../shared/cases/pglib-large/pglib_opf_case1354_pegase.m"])
    ap.add_argument("--n", type=int, default=0, help="sampled loads (0: nominal load only)")
    ap.add_argument("--cap", type=float, default=120.0, help="IPOPT wall-time cap per solve, s")
    ap.add_argument("--methods", nargs="+", default=["joint", "split", "split_warm"])
    args = ap.parse_args()
    opts = {"max_wall_time": float(args.cap), "max_iter": 3000}
    rows = []
    for case in args.cases:
        net = load_case(case)
        nlp = ACOPF(net)
        t0 = time.perf_counter()
        r0 = nlp.solve(net.pd, net.qd, start="flat")
        acopf_wall = time.perf_counter() - t0
        if not r0.success:
            print(f"{net.name}: ACOPF from flat failed ({r0.status}); skipped", flush=True)
            continue
        loads = [(net.pd, net.qd, r0)]
        if args.n:
            var = case_defaults(net.name).get("variation", 0.01)
            pds, qds = sample_loads(net, range(args.n), var, 0)
            loads = []
            for pd_, qd_ in zip(pds, qds):
                r = nlp.solve(pd_, qd_, start=warm_start(None, None, kind="continuation", x=r0.x, lam_x=r0.lam_x,
                                                         lam_g=r0.lam_g))
                if r.success:
                    loads.append((pd_, qd_, r))
        t0 = time.perf_counter()
        lag = {"joint": PartialLagrangian(net, split=False), "split": PartialLagrangian(net, split=True)}
        lag["split_warm"] = lag["split"]
        build = time.perf_counter() - t0
        for k, (pd_, qd_, r) in enumerate(loads):
            p = lag["split"].params(pd_, qd_, r.lam_p, r.lam_q)
            for m in args.methods:
                L = lag[m]
                if m == "split_warm":
                    status, it, t, x = split_warm(L, r, {**L.default_options, **opts})
                else:
                    lr = L.solve(r.lam_p, r.lam_q, pd_, qd_, options=opts)
                    status, it, t, x = lr.status, lr.iterations, lr.solve_time_s, L.pack(lr.va, lr.vm, lr.pg, lr.qg)
                value = float(L._value_fn(x, p)) if np.all(np.isfinite(x)) else float("nan")
                row = {"case": net.name, "buses": net.n_bus, "load": k, "acopf_iters": r0.iterations,
                       "acopf_s": r0.solve_time_s, "acopf_wall_s": acopf_wall, "build_s": build, "method": m,
                       "status": status, "iters": it, "ipopt_s": t, "L": value, "f_star": r.objective,
                       "max_dva": float(np.max(np.abs(L.unpack(x)[0] - r.va)))}
                rows.append(row)
                print(row, flush=True)
    head = ("| network | buses | load | ACOPF from flat: iters, IPOPT s | method | status | iterations | IPOPT time [s] | "
            "L_mu at result | L_mu - f* | max abs(va - va*) [rad] |\n|---|---|---|---|---|---|---|---|---|---|---|")
    body = "\n".join(f"| {r['case']} | {r['buses']} | {r['load'] if args.n else 'nominal'} | {r['acopf_iters']}, "
                     f"{r['acopf_s']:.2f} | {r['method']} | {r['status']} | {r['iters']} | {r['ipopt_s']:.2f} | "
                     f"{r['L']:.4f} | {r['L'] - r['f_star']:+.4f} | {r['max_dva']:.2e} |" for r in rows)
    meta = (f"Machine: {os.cpu_count()} cores ({cpu_model()}); {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; "
            f"1-minute load average at the end {os.getloadavg()[0]:.1f}; `OMP_NUM_THREADS=1 .venv/bin/python "
            f"benchmarks/bench_lagrangian_scale.py {' '.join(sys.argv[1:])}`; cap {args.cap:.0f} s IPOPT wall time "
            f"per solve.")
    text = f"\n{meta}\n\n{head}\n{body}\n"
    print(text)
    with open(Path(__file__).with_name("RESULTS_lagrangian_scale.md"), "a") as f:
        f.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
