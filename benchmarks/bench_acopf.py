"""ACOPF speed: CasADi/IPOPT (acopfbench.opf.acopf) against PYPOWER's runopf on the same loads.

For each case: build time of :class:`ACOPF` (NLP + default IPOPT solver), then ``--samples`` load
vectors drawn uniformly within +-1 % per bus (one factor per bus applied to Pd and Qd, seeded),
each solved from a flat start; reported are the median IPOPT time (``SolveResult.solve_time_s``,
IPOPT's own statistics), the median wall time of a ``solve()`` call, and PYPOWER's median
``runopf`` wall time on the first ``--pp-samples`` of the same loads, with the speed-up
(PYPOWER wall / our wall) and the largest objective difference between the two.  Peak resident
memory is measured in a fresh process that only imports and builds case300.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_acopf.py

writes the table to benchmarks/RESULTS_acopf.md (``--out``) and prints it.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import platform
import shlex
import subprocess
import sys
import time
import warnings
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one IPOPT thread (importing acopfbench sets nothing: core/threads.py)

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from acopfbench.grid import matpower as mp  # noqa: E402
from acopfbench.opf.acopf import ACOPF  # noqa: E402
from acopfbench.grid.network import read_network  # noqa: E402
from tests.conftest import BASE_MATPOWER, PGLIB, pypower_ppc, pypower_runopf  # noqa: E402

CASES = {
    "case39": BASE_MATPOWER / "case39.m",
    "case118": BASE_MATPOWER / "case118.m",
    "pglib_opf_case300_ieee": PGLIB / "pglib_opf_case300_ieee.m",
}
RSS_CASES = {"pglib_opf_case300_ieee": PGLIB / "pglib_opf_case300_ieee.m", "case300": BASE_MATPOWER / "case300.m"}

_RSS_SNIPPET = """
import resource, sys, psutil
sys.path.insert(0, {root!r})
from acopfbench.grid.network import read_network
from acopfbench.opf.acopf import ACOPF
proc = psutil.Process()
out = [proc.memory_info().rss / 2**20, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024]
m = ACOPF(read_network({path!r}))
out += [proc.memory_info().rss / 2**20, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024]
print(*out)
"""


def sample_loads(net, n: int, seed: int):
    """(n, n_bus) loads: pd * u, qd * u with u ~ U(0.99, 1.01) per bus and sample."""
    u = np.random.default_rng(seed).uniform(0.99, 1.01, size=(n, net.n_bus))
    return net.pd * u, net.qd * u


def bench_case(name: str, path: Path, n: int, n_pp: int, seed: int) -> dict:
    net = read_network(path)
    t0 = time.perf_counter()
    m = ACOPF(net)
    build_s = time.perf_counter() - t0
    pd, qd = sample_loads(net, n, seed)
    wall, ipopt, iters, obj = [], [], [], []
    for k in range(n):
        t0 = time.perf_counter()
        r = m.solve(pd=pd[k], qd=qd[k], start="flat")
        wall.append(time.perf_counter() - t0)
        if not r.success:
            raise RuntimeError(f"{name}: sample {k} failed ({r.status})")
        ipopt.append(r.solve_time_s)
        iters.append(r.iterations)
        obj.append(r.objective)

    keep = net.case.bus[:, mp.BUS_TYPE] != mp.NONE
    pp_wall, pp_gap, pp_fail = [], [], 0
    for k in range(n_pp):
        pd_mw = net.case.bus[:, mp.PD].copy()
        qd_mvar = net.case.bus[:, mp.QD].copy()
        pd_mw[keep] = pd[k] * net.base_mva
        qd_mvar[keep] = qd[k] * net.base_mva
        ppc = pypower_ppc(net.case, pd_mw, qd_mvar)
        t0 = time.perf_counter()
        rp = pypower_runopf(ppc)
        pp_wall.append(time.perf_counter() - t0)
        if rp["success"]:
            pp_gap.append(abs(rp["f"] - obj[k]) / abs(rp["f"]))
        else:  # counted, timed, and left out of the objective comparison
            pp_fail += 1
    return {
        "case": name, "n_bus": net.n_bus, "build_s": build_s, "n": n, "n_pp": n_pp,
        "ipopt_s": float(np.median(ipopt)), "wall_s": float(np.median(wall)), "iters": float(np.median(iters)),
        "pp_wall_s": float(np.median(pp_wall)), "speedup": float(np.median(pp_wall) / np.median(wall)),
        "max_rel_gap": float(max(pp_gap)) if pp_gap else float("nan"), "pp_fail": pp_fail,
    }


def rss_mb(path: Path) -> list[float]:
    """Fresh interpreter: [RSS, peak RSS] after the imports, then [RSS, peak RSS] after building the
    ACOPF of ``path``, in MiB (psutil's current RSS; ``ru_maxrss``, KiB on Linux, for the peak)."""
    env = dict(os.environ, OMP_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", _RSS_SNIPPET.format(root=str(ROOT), path=str(path))],
                         capture_output=True, text=True, check=True, env=env).stdout.split()
    return [float(v) for v in out]


def machine() -> str:
    model = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import casadi
    import pypower

    ver = getattr(pypower, "__version__", None)
    if ver is None:
        from importlib.metadata import version
        ver = version("PYPOWER")
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "OMP_THREAD_LIMIT")}
    nproc = subprocess.run(["nproc"], capture_output=True, text=True, env=env).stdout.strip()
    return (f"`nproc` = {nproc} (without OMP_NUM_THREADS, which nproc honours), "
            f"{model}; Python {platform.python_version()}, CasADi {casadi.__version__} (IPOPT, MUMPS), "
            f"PYPOWER {ver}, numpy {np.__version__}; OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=20)
    ap.add_argument("--pp-samples", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "RESULTS_acopf.md")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")

    load_before = os.getloadavg()[0]
    rows = [bench_case(name, path, args.samples, min(args.pp_samples, args.samples), args.seed)
            for name, path in CASES.items()]
    rss = {name: rss_mb(path) for name, path in RSS_CASES.items()}
    load_after = os.getloadavg()[0]

    lines = [
        "| case | buses | build (s) | IPOPT median (s) | solve() wall median (s) | IPOPT iters (median) "
        "| PYPOWER runopf median (s) | PYPOWER failures | speed-up (wall) | max rel. objective gap |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        lines.append(f"| {r['case']} | {r['n_bus']} | {r['build_s']:.3f} | {r['ipopt_s']:.4f} | {r['wall_s']:.4f} "
                     f"| {r['iters']:.0f} | {r['pp_wall_s']:.3f} (n={r['n_pp']}) | {r['pp_fail']}/{r['n_pp']} "
                     f"| {r['speedup']:.1f}x | {r['max_rel_gap']:.1e} |")
    lines += ["", "| memory, fresh process | RSS after imports (MiB) | RSS after building ACOPF (MiB) "
              "| peak RSS after building (MiB) |", "| --- | ---: | ---: | ---: |"]
    for name, (rss0, _, rss1, peak1) in rss.items():
        lines.append(f"| {name} | {rss0:.0f} | {rss1:.0f} | {peak1:.0f} |")
    table = "\n".join(lines)

    cmd = "OMP_NUM_THREADS=1 .venv/bin/python " + " ".join(
        shlex.quote(a) for a in [str(Path(sys.argv[0]).resolve().relative_to(ROOT))] + (argv or sys.argv[1:]))
    doc = f"""# ACOPF benchmark: acopfbench (CasADi SX + IPOPT) vs PYPOWER runopf

- date: {_dt.datetime.now().astimezone().strftime('%Y-%m-%d %H:%M %Z')}
- machine: {machine()}
- command: `{cmd}`
- loads: {args.samples} samples per case, Pd and Qd of every bus scaled by one factor U(0.99, 1.01) (seed {args.seed});
  flat start; PYPOWER (PIPS, MATPOWER's default tolerances, its own mid-bounds start) on the first samples
  of the same loads, built from the file's tables.
- build: `ACOPF(net)` wall time (CasADi SX expressions, NLP function, IPOPT solver object).
- IPOPT: IPOPT's own wall time from `solver.stats()` (`SolveResult.solve_time_s`); solve() wall adds
  start construction, argument marshalling and result unpacking.
- speed-up: PYPOWER median wall / our median solve() wall; gap: max |f_ours - f_pypower| / f_pypower
  over the samples PYPOWER solved.  A PYPOWER failure ("Numerically failed") is timed and counted but
  has no objective to compare; every one of our solves succeeded (the script stops otherwise).
- memory: a fresh interpreter that imports acopfbench and builds the case: current RSS (psutil) before
  and after the build, and the peak (`ru_maxrss`) at the end.
- timings come from a machine shared with other jobs (1-minute load average {load_before:.1f} at the
  start, {load_after:.1f} at the end): both solvers slow down together, the ratio less than the times.

{table}
"""
    args.out.write_text(doc)
    print(doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
