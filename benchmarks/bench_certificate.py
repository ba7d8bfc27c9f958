"""Certificates: rigorous lower bounds (acopfbench.certify.certificate) per network and relaxation, with their cost.

For each network and relaxation (``soc``: Jabr / PowerModels SOCWR; ``sdp``: the chordal SDP
relaxation; ``soc_ipopt``: acopfbench.certify.relaxation's IPOPT bound, not rigorous, for comparison) one
fresh interpreter builds the relaxation and bounds the nominal load and ``--samples`` loads of the
dataset sampler (``acopfbench.data.labelling.sample_loads``, the case's default variation, seed 0); the
global label of each load is the ACOPF from the flat start.  Reported: the largest gap
``(f_global - f_lower) / f_global`` over the loads and the nominal one, how many are certified
(gap <= 1e-4), the build time, the median solver time (Clarabel's / IPOPT's own), the median time
of the exact proof, the largest clique, and the peak resident memory of the process (``ru_maxrss``)
with the RSS before the relaxation was built.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_certificate.py

writes benchmarks/RESULTS_certificate.md (``--out``) and prints it.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one IPOPT thread (importing acopfbench sets nothing: core/threads.py)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from acopfbench.tracking.provenance import cpu_model  # noqa: E402

PGLIB = Path(os.environ.get("ACOPFBENCH_CASES", ROOT.parent / "shared" / "cases")) / "pglib"
CASES = ["22", "39", "118", *(str(PGLIB / f"pglib_opf_{c}.m") for c in ("case5_pjm", "case30_ieee", "case118_ieee"))]
KINDS = ["soc_ipopt", "soc", "sdp"]


def one(case: str, kind: str, n_samples: int) -> dict:
    """Run in a fresh interpreter: build, bound every load, measure."""
    import resource

    import numpy as np
    import psutil

    from acopfbench.opf.acopf import ACOPF
    from acopfbench.grid.cases import case_defaults, load_case
    from acopfbench.data.labelling import sample_loads
    from acopfbench.certify.relaxation import SOCRelaxation

    net = load_case(case)
    ac = ACOPF(net)
    var = case_defaults(net.name).get("variation", 0.01)
    pds, qds = sample_loads(net, range(n_samples), var, 0)
    loads = [(net.pd, net.qd)] + list(zip(pds, qds))
    labels = [ac.solve(pd, qd, start="flat") for pd, qd in loads]
    proc = psutil.Process()
    rss0 = proc.memory_info().rss / 2 ** 20
    t0 = time.perf_counter()
    if kind == "soc_ipopt":
        rel = SOCRelaxation(net)
    else:
        from acopfbench.certify.conic import ConicRelaxation
        rel = ConicRelaxation(net, kind)
    build = time.perf_counter() - t0
    gaps, solve_t, verify_t, statuses = [], [], [], []
    for (pd, qd), lab in zip(loads, labels):
        r = rel.solve(pd, qd)
        statuses.append(r.status)
        solve_t.append(r.solve_time_s)
        verify_t.append(getattr(r, "verify_time_s", float("nan")))
        ok = lab.success and r.success
        gaps.append((lab.objective - r.lower_bound) / lab.objective if ok else float("nan"))
    g = np.array(gaps)
    return {"case": net.name, "n_bus": net.n_bus, "kind": kind, "n_loads": len(loads),
            "f_global_nominal": labels[0].objective, "bound_nominal": float("nan") if not np.isfinite(g[0])
            else labels[0].objective * (1 - g[0]), "gap_nominal": g[0], "gap_max": float(np.nanmax(g)),
            "n_bounded": int(np.isfinite(g).sum()), "n_certified": int(np.sum(g <= 1e-4)),
            "build_s": build, "solve_median_s": float(np.median(solve_t)),
            "verify_median_s": float(np.nanmedian(verify_t)) if kind != "soc_ipopt" else float("nan"),
            "max_clique": getattr(rel, "max_clique", 2), "statuses": sorted(set(statuses)),
            "rss_before_mib": rss0, "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def _fmt(x, f):
    return "nan" if x != x else format(x, f)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="*", default=CASES)
    ap.add_argument("--kinds", nargs="*", default=KINDS)
    ap.add_argument("--samples", type=int, default=20, help="sampled loads per network besides the nominal one")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "RESULTS_certificate.md"))
    ap.add_argument("--one", nargs=2, metavar=("CASE", "KIND"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print(json.dumps(one(args.one[0], args.one[1], args.samples)))
        return
    rows = []
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
    for case in args.cases:
        if case.startswith("/") and not Path(case).is_file():
            print(f"skip {case}: not available", file=sys.stderr)
            continue
        for kind in args.kinds:
            out = subprocess.run([sys.executable, __file__, "--one", case, kind, "--samples", str(args.samples)],
                                 capture_output=True, text=True, env=env, timeout=3600)
            if out.returncode != 0:
                raise SystemExit(f"{case} {kind} failed:\n{out.stderr}")
            rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
            r = rows[-1]
            print(f"{r['case']} {kind}: gap {r['gap_nominal']:.3e} (max {r['gap_max']:.3e}), "
                  f"{r['n_certified']}/{r['n_loads']} certified, solve {r['solve_median_s']:.3f} s, "
                  f"peak {r['peak_rss_mib']:.0f} MiB", file=sys.stderr)
    import casadi
    import clarabel
    import numpy
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = float("nan")
    cmd = "OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_certificate.py" + (
        " " + shlex.join(sys.argv[1:]) if sys.argv[1:] else "")
    names = {"soc_ipopt": "SOC, IPOPT primal (not rigorous)", "soc": "SOC, Clarabel + proof",
             "sdp": "chordal SDP, Clarabel + proof"}
    lines = [
        "# Certificates: rigorous lower bounds on the ACOPF (acopfbench.certify.certificate)",
        "",
        f"- date: {_dt.datetime.now(_dt.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}",
        f"- machine: `nproc` = {os.cpu_count()}, {cpu_model()}; Python "
        f"{platform.python_version()}, Clarabel {clarabel.__version__}, CasADi {casadi.__version__}, numpy "
        f"{numpy.__version__}; OMP_NUM_THREADS={env['OMP_NUM_THREADS']}; 1-minute load average {load:.1f} at the end",
        f"- command: `{cmd}`",
        f"- loads: the nominal load and {args.samples} loads of `labelling.sample_loads` (the case's default "
        "variation, seed 0); global label = ACOPF from the flat start; gap = (f_global - f_lower) / f_global, "
        "certified when <= 1e-4.",
        "- times: build = constructing the relaxation; solve = the solver's own time (Clarabel `solve_time`, "
        "IPOPT `t_wall_total`), median over the loads; proof = the exact evaluation of the dual bound, median.",
        "- memory: a fresh interpreter per row; RSS (psutil) after the imports and the labels' ACOPF solves, "
        "before the relaxation is built, and the peak (`ru_maxrss`) at the end.",
        "",
        "| network | buses | relaxation | bound, nominal ($/h) | gap, nominal | gap, max over loads | certified | "
        "largest clique | build (s) | solve median (s) | proof median (s) | RSS before (MiB) | peak RSS (MiB) | "
        "solver statuses |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['n_bus']} | {names.get(r['kind'], r['kind'])} | {_fmt(r['bound_nominal'], '.3f')} | "
            f"{_fmt(r['gap_nominal'], '.2e')} | {_fmt(r['gap_max'], '.2e')} | {r['n_certified']}/{r['n_loads']} | "
            f"{r['max_clique']} | {r['build_s']:.3f} | {r['solve_median_s']:.3f} | {_fmt(r['verify_median_s'], '.3f')} | "
            f"{r['rss_before_mib']:.0f} | {r['peak_rss_mib']:.0f} | {', '.join(r['statuses'])} |")
    text = "\n".join(lines) + "\n"
    Path(args.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
