"""Benchmark: memory and time of one ACOPF solve at scale (issue 12).

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_memory.py [--cases 300 500 1354 2000] [--out FILE]

Each network runs in a fresh Python process (``--one CASE``): the case is read, the CasADi/IPOPT
problem built (:class:`acopfbench.opf.acopf.ACOPF`, timed: CasADi build), the nominal load solved from
the flat start (IPOPT's own time ``t_wall_total`` and the share of it in CasADi's function
evaluations, ``t_wall_nlp_f/g/grad_f/jac_g/hess_l`` of ``solver.stats()``), then solved again
with IPOPT's ``print_timing_statistics`` (its stdout captured) for the share in the linear solver
(MUMPS: symbolic factorisation, factorisation, back-solves).  The peak resident set is the
process's ``ru_maxrss`` after both solves (build + solve, interpreter and imports included).
Beside them: the PGLib baseline's published AC times (PowerModels + IPOPT with ma27, their
hardware), from ``shared/cases/pglib-large/SOURCES.md``.  Writes ``benchmarks/RESULTS_memory.md``.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import re
import resource
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ["OMP_NUM_THREADS"] = "1"

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CASES_DIR = Path(os.environ.get("ACOPFBENCH_CASES", ROOT.parent / "shared" / "cases"))
FILES = {"300": "pglib/pglib_opf_case300_ieee.m", "500": "pglib-large/pglib_opf_case500_goc.m",
         "1354": "pglib-large/pglib_opf_case1354_pegase.m", "2000": "pglib-large/pglib_opf_case2000_goc.m",
         "2869": "pglib-large/pglib_opf_case2869_pegase.m"}
#: PGLib v23.07 BASELINE.md AC solve times (s), as copied in pglib-large/SOURCES.md
PGLIB_AC_TIME = {"500": "<1", "1354": "5", "2000": "8", "2869": "13"}
FN_KEYS = ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l")
LINEAR_KEYS = ("LinearSystemSymbolicFactorization", "LinearSystemFactorization", "LinearSystemBackSolve")
LIMIT_MB = 1024.0


def _captured_solve(nlp, options: dict) -> tuple[object, str]:
    """Solve the nominal load from flat with ``options``, IPOPT's stdout (fd 1) captured."""
    sys.stdout.flush()
    saved = os.dup(1)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 1)
        try:
            res = nlp.solve(start="flat", options=options)
        finally:
            sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)
        tmp.seek(0)
        return res, tmp.read().decode(errors="replace")


def _timing(text: str, key: str, which: str = "wall") -> float:
    """IPOPT's ``print_timing_statistics`` entry ``key``: its CPU (``cpu``) or wall (``wall``) seconds."""
    m = re.search(rf"^\s*{key}\.*:\s*([0-9.eE+-]+)\s*\(sys:\s*\S+\s*wall:\s*([0-9.eE+-]+)\)", text, re.M)
    return float(m.group(1 if which == "cpu" else 2)) if m else float("nan")


def one(case: str) -> dict:
    """The measurements of one network (run in a fresh process)."""
    from acopfbench.opf.acopf import ACOPF
    from acopfbench.grid.cases import load_case

    t0 = time.perf_counter()
    net = load_case(str(CASES_DIR / FILES[case]))
    t_read = time.perf_counter() - t0
    c0 = time.process_time()
    nlp = ACOPF(net)
    build_cpu = time.process_time() - c0
    rss_built = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    res = nlp.solve(start="flat")
    st = nlp.solver().stats()
    out = {"case": case, "network": net.name, "buses": net.n_bus, "branches": net.n_branch, "n_x": nlp.nx,
           "n_g": nlp.ng_constraints, "read_s": t_read, "build_s": nlp.build_time_s, "build_cpu_s": build_cpu,
           "status": res.status, "iterations": res.iterations, "objective": res.objective}
    for clock in ("wall", "proc"):
        total = float(st[f"t_{clock}_total"])
        fn = sum(float(st.get(f"t_{clock}_{k}", 0.0)) for k in FN_KEYS)
        out.update({f"ipopt_{clock}_s": total, f"fn_{clock}_s": fn, f"fn_{clock}_share": fn / total})
    res2, text = _captured_solve(nlp, {"print_timing_statistics": "yes", "print_level": 5})
    for clock in ("wall", "cpu"):
        lin = sum(_timing(text, k, clock) for k in LINEAR_KEYS)
        overall = _timing(text, "OverallAlgorithm", clock)
        out.update({f"linear_{clock}_s": lin, f"linear_{clock}_share": lin / overall if overall > 0 else float("nan"),
                    f"timing_run_{clock}_s": overall})
    out.update(timing_run_status=res2.status, rss_after_build_mb=rss_built,
               peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    return out


def table(rows: list[dict]) -> str:
    head = ("| network | buses | n_x / n_g | iterations | CasADi build wall / CPU [s] | IPOPT wall / CPU [s] "
            "| in function evaluation (CPU) | in linear solver, MUMPS (CPU) | RSS after build [MB] | peak RSS [MB] "
            "| PGLib baseline AC time [s] |\n|---|---|---|---|---|---|---|---|---|---|---|\n")
    lines = [f"| {r['network']} | {r['buses']} | {r['n_x']} / {r['n_g']} | {r['iterations']} "
             f"| {r['build_s']:.2f} / {r['build_cpu_s']:.2f} | {r['ipopt_wall_s']:.2f} / {r['ipopt_proc_s']:.2f} "
             f"| {100 * r['fn_proc_share']:.1f} % | {100 * r['linear_cpu_share']:.1f} % "
             f"| {r['rss_after_build_mb']:.0f} | {r['peak_rss_mb']:.0f} | {PGLIB_AC_TIME.get(r['case'], 'n/a')} |"
             for r in rows]
    return head + "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=["300", "1354", "2000"], choices=sorted(FILES))
    ap.add_argument("--one", choices=sorted(FILES), help=argparse.SUPPRESS)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "RESULTS_memory.md"))
    a = ap.parse_args(argv)
    if a.one:
        print("RESULT " + json.dumps(one(a.one)), flush=True)
        return 0
    rows = []
    for c in a.cases:
        p = subprocess.run([sys.executable, __file__, "--one", c], capture_output=True, text=True, check=True)
        line = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")][-1]
        rows.append(json.loads(line[len("RESULT "):]))
        print(json.dumps(rows[-1]), flush=True)
    from acopfbench.tracking.provenance import cpu_model
    load = open("/proc/loadavg").read().split()[0] if os.path.exists("/proc/loadavg") else "n/a"
    ok = all(r["peak_rss_mb"] < LIMIT_MB for r in rows)
    text = (f"# Memory and time of one ACOPF solve at scale\n\n"
            f"`OMP_NUM_THREADS=1 {Path(sys.executable).name} benchmarks/bench_memory.py {shlex.join(sys.argv[1:])}`"
            f" ({_dt.datetime.now(_dt.timezone.utc):%Y-%m-%d %H:%M} UTC, {cpu_model()}, 1-min load average {load}; "
            f"each network in a fresh process; nominal load, flat start, MUMPS)\n\n" + table(rows) +
            f"\nPeak resident set below {LIMIT_MB:.0f} MB on every network: {'yes' if ok else 'NO'}. "
            "Function evaluation: CasADi's `t_proc_nlp_*` over `t_proc_total` (process CPU time, robust to other "
            "processes on the cores; the wall-clock figures are in the JSON); linear solver: IPOPT's "
            "`print_timing_statistics` CPU seconds (symbolic factorisation + factorisation + back-solves over "
            "OverallAlgorithm) in a second, identical solve; build CPU: `time.process_time()` around the build. The PGLib times are PowerModels + IPOPT with ma27 on the PGLib "
            "maintainers' hardware (wall time including the model build), not this machine.\n\n"
            "```json\n" + json.dumps(rows, indent=1) + "\n```\n")
    Path(a.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
