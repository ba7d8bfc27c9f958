"""Global optimality at nominal load by SCIP's spatial branch-and-bound (acopfbench.certify.global_opt).

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_global.py [--cases case9mod case39mod1 case39mod2]
                                                                   [--time-limit 1800] [--no-start] [--no-cut]

For each network (a file of ``$ACOPFBENCH_CASES/bukhsh``, or a bundled name): discovery as the
``discover`` command runs it (escalated) gives the best optimum known; the rigorous certificate
(SOC, then the chordal SDP) gives a lower bound; SCIP then gets the best optimum as its first
incumbent and the certificate's bound as a cut on the cost (``--no-start``/``--no-cut`` leave them
out), with a time limit.  Each network's record is kept in ``runs/bench_global/<case>.json``
(resumable: a network already done is not rerun); the table goes to ``benchmarks/RESULTS_global.md``, the
records, by network, to ``benchmarks/RESULTS_global.json`` (the atlas's global-solver column).  A name of
an atlas variant (``WB5+vm0.9_1.1``, :data:`acopfbench.reporting.atlas_inputs.VARIANT_MODIFICATIONS`) is that
file with its modifications.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one IPOPT thread (importing acopfbench sets nothing: core/threads.py)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from acopfbench.app.discover import ESCALATE_BELOW  # noqa: E402
from acopfbench.certify.certificate import Certifier  # noqa: E402
from acopfbench.certify.global_opt import global_bound  # noqa: E402
from acopfbench.discovery.search import discover  # noqa: E402
from acopfbench.grid.cases import load_case  # noqa: E402
from acopfbench.tracking.provenance import cpu_model  # noqa: E402

BUKHSH = Path(os.environ.get("ACOPFBENCH_CASES", ROOT.parent / "shared" / "cases")) / "bukhsh"
STATE = ROOT / "runs" / "bench_global"
OUT = Path(__file__).with_name("RESULTS_global.md")
OUT_JSON = Path(__file__).with_name("RESULTS_global.json")


def network(name: str):
    """A file of the archive, a bundled name, or an atlas variant (``WB5+vm0.9_1.1``: file + modifications)."""
    from acopfbench.grid.modify import apply_modifications
    from acopfbench.reporting.atlas_inputs import VARIANT_MODIFICATIONS
    base, mods = VARIANT_MODIFICATIONS.get(name, (name, None))
    f = BUKHSH / f"{base}.m"
    return apply_modifications(load_case(str(f) if f.is_file() else base), mods)


def run_one(name: str, time_limit: float, use_start: bool, use_cut: bool) -> dict:
    net = network(name)
    t0 = time.perf_counter()
    disc = discover(net, escalate_below=ESCALATE_BELOW)
    best = min(disc.optima, key=lambda o: o.objective)
    t_disc = time.perf_counter() - t0
    cert, gap, ok = Certifier(net).certify(best.objective)
    lower = float(cert.lower_bound) if cert is not None and cert.success else None
    g = global_bound(net, time_limit_s=time_limit, start=best.result if use_start else None,
                     lower=lower if use_cut else None)
    return {"case": net.name, "n_bus": net.n_bus, "optima": len(disc.optima), "best": best.objective,
            "discovery_s": t_disc, "relaxation": cert.kind if cert is not None else "", "relaxation_bound": lower,
            "relaxation_gap": gap, "start_given": use_start, "cut_given": use_cut, **g.as_dict(),
            "global_vs_best": (best.objective - g.lower_bound) / best.objective,
            "cpu": cpu_model(), "load_avg": open("/proc/loadavg").read().split()[:3],
            "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}


def table(records: list[dict]) -> str:
    L = ["# Global optimality at nominal load: SCIP spatial branch-and-bound",
         "", "Command: `OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_global.py [--cases NAME ...]` (the last: `"
         + " ".join(["bench_global.py", *sys.argv[1:]]) + "`); every record kept in `RESULTS_global.json` is a row, "
         "each run with the start and the cut given and a 1800 s limit; its date and load "
         "are in the last column. The 2026-12-19 rows ran three at once beside other jobs (load average 11-15).",
         "", "SCIP gets the best optimum discovery found (escalated search) as its first incumbent and the rigorous "
         "convex bound (SOC, then chordal SDP) as a cut on the cost; *lower bound* is what SCIP proved, *gap* = "
         "(best - lower) / best. Proved when gap <= 1e-6 (SCIP's feasibility tolerance 1e-6).", "",
         "| network | buses | optima | best optimum ($/h) | relaxation bound (kind, gap) | SCIP lower bound | gap | "
         "status | proved | time (s) | nodes | dropped constraints | SCIP | machine, load |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in records:
        rel = (f"{r['relaxation_bound']:.2f} ({r['relaxation']}, {r['relaxation_gap']:.2e})"
               if r["relaxation_bound"] is not None else "none")
        L.append(f"| {r['case']} | {r['n_bus']} | {r['optima']} | {r['best']:.4f} | {rel} | {r['lower_bound']:.4f} | "
                 f"{r['gap']:.2e} | {r['status']} | {'yes' if r['proved'] else 'no'} | {r['time_s']:.0f} | "
                 f"{r['nodes']} | {'; '.join(r['relaxed']) or 'none'} | {r['scip_version']} | "
                 f"{r['cpu']}, {' '.join(r['load_avg'])} ({r['date']}) |")
    return "\n".join(L) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=["case9mod", "case39mod1", "case39mod2"])
    ap.add_argument("--time-limit", type=float, default=1800.0)
    ap.add_argument("--no-start", action="store_true")
    ap.add_argument("--no-cut", action="store_true")
    a = ap.parse_args(argv)
    STATE.mkdir(parents=True, exist_ok=True)
    records = []
    for name in a.cases:
        f = STATE / f"{name}{'-nostart' if a.no_start else ''}{'-nocut' if a.no_cut else ''}.json"
        if not f.is_file():
            print(f"[bench_global] {name}: discovery, certificate, SCIP (limit {a.time_limit:.0f} s)", flush=True)
            f.write_text(json.dumps(run_one(name, a.time_limit, not a.no_start, not a.no_cut), indent=1, default=str))
        r = json.loads(f.read_text())
        print(f"[bench_global] {name}: lower {r['lower_bound']:.4f}, best {r['best']:.4f}, gap {r['gap']:.2e}, "
              f"{r['status']}, {r['time_s']:.0f} s", flush=True)
        records.append(r)
    # every record kept so far, by network (the atlas's global-solver column reads it), and their table
    known = json.loads(OUT_JSON.read_text()) if OUT_JSON.is_file() else {}
    known.update({r["case"]: r for r in records})
    OUT_JSON.write_text(json.dumps(known, indent=1, sort_keys=True, default=str) + "\n")
    OUT.write_text(table(list(known.values())))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
