"""case39mod2: are the optima the archive lists but discovery misses merged by our tolerances?

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/check_case39mod2_groups.py

Runs the default (escalated) discovery with a per-start cache (runs/case39mod2-starts), then regroups
every converged start under tighter tolerances: objective 1e-6 (ours) / 1e-8 / 1e-10 relative, states
1e-3 (ours) / 1e-5, and prints the number of groups for each."""
import glob
import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one IPOPT thread (importing acopfbench sets nothing: core/threads.py)

import numpy as np  # noqa: E402

from acopfbench.grid.cases import load_case  # noqa: E402
from acopfbench.opf.acopf import ACOPF  # noqa: E402
from acopfbench.discovery.search import discover  # noqa: E402
from acopfbench.discovery.runner import _read, to_result  # noqa: E402
ROOT = Path(__file__).resolve().parents[1]
CACHE = str(ROOT / "runs" / "case39mod2-starts")
BUKHSH = Path(os.environ.get("ACOPFBENCH_CASES", ROOT.parent / "shared" / "cases")) / "bukhsh"
net = load_case(str(BUKHSH / "case39mod2.m"))
res = discover(net, cache=CACHE, n_jobs=2)
print("default discovery:", len(res.optima), "optima,", res.starts, "starts,", res.converged, "converged")
for o in res.optima:
    print(f"  {o.objective:.4f} hits {o.hits} variants {len(o.variants)} by {o.found_by}")
nlp = ACOPF(net)
pd, qd = nlp.loads(None, None)
pts = []
for f in glob.glob(CACHE + "/*.npz"):
    r = to_result(nlp, _read(f), pd, qd)
    if r.success:
        pts.append(r)
print("converged points in the cache:", len(pts))
def groups(obj_rtol, v_atol, by_state):
    reps = []
    for p in sorted(pts, key=lambda r: r.objective):
        for q in reps:
            if abs(p.objective - q.objective) <= obj_rtol * abs(q.objective):
                if not by_state:
                    break
                dva = np.angle(np.exp(1j * (p.va - q.va)))
                if np.max(np.abs(p.vm - q.vm)) <= v_atol and np.max(np.abs(dva)) <= v_atol:
                    break
        else:
            reps.append(p)
    return reps
for rt, va, st in ((1e-6, 1e-3, False), (1e-8, 1e-3, False), (1e-10, 1e-3, False), (1e-6, 1e-3, True), (1e-8, 1e-5, True)):
    g = groups(rt, va, st)
    objs = sorted(r.objective for r in g)
    print(f"obj_rtol {rt:g}{', states within %g' % va if st else ''}: {len(g)} groups; spread "
          f"{100 * (objs[-1] - objs[0]) / objs[0]:.3f} %; objectives {', '.join(f'{o:.3f}' for o in objs[:40])}")
