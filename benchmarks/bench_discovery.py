"""Benchmark: default discovery (``python -m acopfbench.discover CASE``) on the Bukhsh et al. archive
against the archive's counts and spreads (issue 11).

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_discovery.py [--cases WB5mod case9mod ...]
        [--jobs N] [--out FILE] [--fresh]

For each network (files under ``$ACOPFBENCH_CASES/bukhsh``, default ``../shared/cases/bukhsh``
from the repository root) the discovery with escalation (`--escalate`, 0.8) runs once; its record (optima, spread, per-strategy
starts, hits and time) is kept in ``runs/bench_discovery/<network>.json`` and the run
resumes per network: a network whose record is there is not run again (``--fresh`` reruns).  The
variant rows solve what the archive describes where the file differs (``WB5 vm +-10 %``: WB5.m
with the voltage bounds [0.9, 1.1] that the archive's WB5mod entry names, instead of WB5mod.m's
other generator limits and costs).  Writes ``benchmarks/RESULTS_discovery.md`` with the 1-minute
load average beside each time (the machine is shared).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import shlex
import sys
import time
from pathlib import Path

os.environ["OMP_NUM_THREADS"] = "1"

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from acopfbench.grid.cases import load_case  # noqa: E402
from acopfbench.discovery.search import discover  # noqa: E402
from acopfbench.app.discover import ESCALATE_BELOW  # noqa: E402
from acopfbench.tracking.provenance import cpu_model  # noqa: E402

BUKHSH = Path(os.environ.get("ACOPFBENCH_CASES", ROOT.parent / "shared" / "cases")) / "bukhsh"
STATE = ROOT / "runs" / "bench_discovery"  # per-network records (ignored by git)
#: The archive's number of optima and spread (%): its LocalOpt index (SOURCES.md); case22loop from
#: KNOWN_OPTIMA.md (30.63 %: the index's 33.69 % row is the 30-bus loop, case30loop); the variant row
#: takes WB5mod's entry.
ARCHIVE = {"WB2": (2, 3.18), "WB3": (2, 0.21), "WB5": (2, 14.34), "LMBM3": (5, 69.94), "case22loop": (2, 30.63),
           "case30loopmod": (3, 132.90), "WB5mod": (3, 117.32), "case9mod": (4, 50.80), "case39mod1": (2, 115.48),
           "case39mod2": (16, 0.53), "case118mod": (3, 50.97), "WB5 vm +-10 %": (3, 117.32)}
DEFAULT_CASES = ("WB2", "WB3", "WB5", "LMBM3", "case22loop", "case30loopmod", "WB5mod", "case9mod", "case39mod1",
                 "case39mod2", "case118mod", "WB5 vm +-10 %")


def network(name: str):
    if name == "WB5 vm +-10 %":
        net = load_case(str(BUKHSH / "WB5.m"))
        net.vmin[:], net.vmax[:] = 0.9, 1.1
        return net
    return load_case(str(BUKHSH / f"{name}.m"))


def run(name: str, jobs: int | None) -> dict:
    net = network(name)
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    res = discover(net, n_jobs=jobs, escalate_below=ESCALATE_BELOW)  # `discover CASE --escalate`
    wall = time.perf_counter() - t0
    d = res.to_dict()
    objs = [o["objective"] for o in d["optima"]]
    d.update(network=name, buses=net.n_bus, wall_s=wall, load_1min=load, load_1min_after=os.getloadavg()[0],
             spread=100 * (max(objs) - min(objs)) / min(objs) if objs else float("nan"))
    return d


def machine() -> str:
    import casadi
    return (f"{os.cpu_count()} logical CPUs, {cpu_model()}; Python {platform.python_version()}, CasADi "
            f"{casadi.__version__} (IPOPT, MUMPS), numpy {np.__version__}; OMP_NUM_THREADS=1")


def table(rows: list[dict]) -> str:
    out = ["| network | buses | archive: optima, spread | found | spread found | objectives ($/h) | first found by "
           "| starts (converged) | escalation rounds | time | load avg (1 min) before / after |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        n, sp = ARCHIVE.get(r["network"], (None, None))
        objs = ", ".join(f"{o['objective']:.2f}" for o in r["optima"])
        by = ", ".join(o["found_by"] for o in r["optima"])
        ok = "" if n is None else (" (all)" if len(r["optima"]) >= n else " (**missing**)")
        out.append(f"| {r['network']} | {r['buses']} | {n}, {sp:.2f} % | {len(r['optima'])}{ok} | {r['spread']:.2f} % "
                   f"| {objs} | {by} | {r['starts']} ({r['converged']}) | {r['rounds']} | {r['wall_s']:.1f} s "
                   f"| {r['load_1min']:.2f} / {r['load_1min_after']:.2f} |")
    return "\n".join(out)


def strategies(rows: list[dict]) -> str:
    out = ["| network | strategy | starts | converged | new optima | time (s) | hits per optimum (index: hits) |",
           "|---|---|---|---|---|---|---|"]
    for r in rows:
        for name, s in r["strategies"].items():
            hits = ", ".join(f"{i}: {n}" for i, n in s["hits"].items()) or "-"
            out.append(f"| {r['network']} | {name} | {s['starts']} | {s['converged']} | {s['new']} | {s['time_s']:.1f} "
                       f"| {hits} |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="*", default=list(DEFAULT_CASES))
    ap.add_argument("--jobs", type=int, default=None, help="discover's n_jobs (default: its own rule)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "RESULTS_discovery.md"))
    ap.add_argument("--fresh", action="store_true", help="rerun networks whose record is kept")
    args = ap.parse_args(argv)
    STATE.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in args.cases:
        path = STATE / f"{name.replace(' ', '_').replace('%', 'pc').replace('+-', 'pm')}.json"
        if path.is_file() and not args.fresh:
            row = json.loads(path.read_text())
        else:
            row = run(name, args.jobs)
            path.write_text(json.dumps(row, default=float))
        print(f"{name}: {len(row['optima'])} optima, spread {row['spread']:.2f} %, {row['wall_s']:.1f} s", flush=True)
        rows.append(row)
    cmd = "OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_discovery.py " + shlex.join(sys.argv[1:])
    text = (f"# Default discovery on the Bukhsh et al. archive\n\n`{cmd.strip()}` on "
            f"{_dt.date.today().isoformat()}; {machine()}. The machine was shared with other jobs: the 1-minute "
            f"load average is given beside every time.\n\n{table(rows)}\n\n## Per strategy\n\n{strategies(rows)}\n")
    Path(args.out).write_text(text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
