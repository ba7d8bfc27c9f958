"""Benchmark: IPOPT's own default start against the MATPOWER flat start (issue 12).

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_default_start.py [--n 20] [--out FILE]

For the bundled networks 22, 39, 118 and, where present, pglib_opf_case300_ieee (under
``$ACOPFBENCH_CASES/pglib``, default ``../shared/cases/pglib`` from the repository root), ``n``
loads sampled +-1 % per bus (:func:`acopfbench.data.labelling.sample_loads`, seed 0) are solved from the
``flat`` and from the ``default`` start (every variable at its bounds' midpoint,
:func:`acopfbench.opf.start.default_start`) under the same IPOPT options.  Reported per network:
convergence of each start, the objective gap between the two where both converged (largest
relative gap, and loads whose optima differ by more than 1e-6 relative), the median IPOPT
iterations and the median IPOPT time (IPOPT's own wall time; medians over all loads, a failed
solve counted with its iterations and time).  Writes ``benchmarks/RESULTS_default_start.md``.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import platform
import shlex
import sys
from pathlib import Path

os.environ["OMP_NUM_THREADS"] = "1"

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from acopfbench.opf.acopf import ACOPF  # noqa: E402
from acopfbench.opf.start import make_start  # noqa: E402
from acopfbench.grid.cases import load_case  # noqa: E402
from acopfbench.data.labelling import sample_loads  # noqa: E402
from acopfbench.tracking.provenance import cpu_model  # noqa: E402

PGLIB = Path(os.environ.get("ACOPFBENCH_CASES", ROOT.parent / "shared" / "cases")) / "pglib"
CASE300 = PGLIB / "pglib_opf_case300_ieee.m"
STARTS = ("flat", "default")
SAME_RTOL = 1e-6  # two optima count as the same within this relative gap


def bench(case: str, n: int, variation: float) -> dict:
    net = load_case(case)
    nlp = ACOPF(net)
    pds, qds = sample_loads(net, range(n), variation, 0)
    nlp.solve(start="flat")  # warm-up, not counted
    res: dict[str, list] = {s: [] for s in STARTS}
    for k in range(n):  # interleaved, the first of the two alternating, so that drift hits both alike
        for s in (STARTS if k % 2 == 0 else STARTS[::-1]):
            res[s].append(nlp.solve(pds[k], qds[k], start=s))
    x_flat, x_def = make_start(nlp, "flat").x0, make_start(nlp, "default").x0
    row = {"network": net.name, "buses": net.n_bus, "n_x": nlp.nx,
           "x_differ": int(np.sum(np.abs(x_flat - x_def) > 1e-12)), "dx_max": float(np.max(np.abs(x_flat - x_def)))}
    for s in STARTS:
        rs = res[s]
        row[f"{s}_conv"] = sum(r.success for r in rs)
        row[f"{s}_iter"] = float(np.median([r.iterations for r in rs]))
        row[f"{s}_time"] = float(np.median([r.solve_time_s for r in rs]))
        row[f"{s}_status"] = sorted({r.status for r in rs if not r.success})
    gaps = [abs(d.objective - f.objective) / abs(f.objective) for f, d in zip(res["flat"], res["default"])
            if f.success and d.success]
    row["both"] = len(gaps)
    row["gap_max"] = max(gaps) if gaps else float("nan")
    row["n_differ"] = sum(g > SAME_RTOL for g in gaps)
    row["lower_default"] = sum(d.objective < f.objective * (1 - SAME_RTOL)
                               for f, d in zip(res["flat"], res["default"]) if f.success and d.success)
    return row


def machine() -> str:
    model = cpu_model()
    import casadi
    return (f"{os.cpu_count()} logical CPUs, {model}; Python {platform.python_version()}, CasADi "
            f"{casadi.__version__} (IPOPT, MUMPS), numpy {np.__version__}; OMP_NUM_THREADS=1")


def table(rows: list[dict], n: int) -> str:
    head = ("| network | buses | x0 entries differing from flat (largest) | flat converged | default converged | both | max rel. objective gap | "
            f"loads with gap > {SAME_RTOL:g} (default lower) | median iter flat / default | "
            "median IPOPT time flat / default (ms) | faster median |")
    lines = [head, "|" + "---|" * 11]
    for r in rows:
        fail = "; ".join(f"{s} failed: {', '.join(r[f'{s}_status'])}" for s in STARTS if r[f"{s}_status"])
        faster = "flat" if r["flat_time"] <= r["default_time"] else "default"
        lines.append(
            f"| {r['network']}{' (' + fail + ')' if fail else ''} | {r['buses']} | "
            f"{r['x_differ']}/{r['n_x']} ({r['dx_max']:.3g}) | {r['flat_conv']}/{n} | "
            f"{r['default_conv']}/{n} | {r['both']} | {r['gap_max']:.2e} | {r['n_differ']} ({r['lower_default']}) | "
            f"{r['flat_iter']:g} / {r['default_iter']:g} | {1e3 * r['flat_time']:.1f} / "
            f"{1e3 * r['default_time']:.1f} | {faster} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--variation", type=float, default=0.01)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "RESULTS_default_start.md"))
    args = ap.parse_args(argv)
    cases = ["22", "39", "118"] + ([str(CASE300)] if CASE300.exists() else [])
    load0 = os.getloadavg()[0]
    rows = []
    for c in cases:
        rows.append(bench(c, args.n, args.variation))
        print(table(rows[-1:], args.n).splitlines()[-1], flush=True)
    load1 = os.getloadavg()[0]
    cmd = "OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_default_start.py " + shlex.join(
        [a for a in (argv if argv is not None else sys.argv[1:]) if not a.startswith("--out")])
    same = [r["network"] for r in rows if r["x_differ"] == 0]
    note = (f"\n- on {', '.join(same)} the default start is the flat start to the last bit (reference angle 0, "
            "vm bounds symmetric about 1, pg and qg at the middle of finite bounds in both): IPOPT runs the same "
            "iterations and their time difference is timing noise, so 'faster median' there says nothing"
            if same else "")
    missing = "" if CASE300.exists() else "\n- pglib_opf_case300_ieee not found under $ACOPFBENCH_CASES/pglib: not run\n"
    text = f"""# IPOPT's default start vs the flat start (issue 12)

- command: `{cmd.strip()}`
- date: {_dt.date.today().isoformat()}
- machine: {machine()}
- loads: {args.n} per network, +-{100 * args.variation:g} % per bus (`sample_loads`, seed 0); IPOPT options
  `acopfbench.opf.acopf.ACOPF_IPOPT_OPTIONS`, the same for both starts
- `flat`: MATPOWER's flat start; `default`: every variable at its bounds' midpoint, 0 where a side is
  unbounded (IPOPT's own start without x0)
- medians over all loads (a failed solve counted with its iterations and time); IPOPT time is
  IPOPT's own wall time; the objective gap is |f_default - f_flat| / f_flat over loads both solved;
  the two starts are solved interleaved per load (which one first alternates), after one untimed
  warm-up solve per network
- timings from a shared machine: 1-minute load average {load0:.1f} at the start, {load1:.1f} at the end{note}{missing}

{table(rows, args.n)}
"""
    Path(args.out).write_text(text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
