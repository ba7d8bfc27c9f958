"""How many optima more starts find per sample under glocal (PGLearn's 1354-bus settings): builds
the first N samples of CASE from every start with K random starts and counts, per sample, the
distinct optima found by the nominal optima's continuations alone, then with the flat start, then
with each random start; prints one JSON line (README "Load samplers").

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/measure_label_starts.py CASE N K [CACHE]
"""
import json, os, sys, time
os.environ.setdefault("OMP_NUM_THREADS", "1")  # one IPOPT thread (importing acopfbench sets nothing: core/threads.py)

import numpy as np  # noqa: E402
from acopfbench.grid.cases import load_case  # noqa: E402
from acopfbench.data.spec import DatasetSpec  # noqa: E402
from acopfbench.data.samplers import make_sampler  # noqa: E402
from acopfbench.data.dataset import build_dataset  # noqa: E402
case, n, k = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
net = load_case(case)
spec = DatasetSpec(net, n_samples=n, shard_size=max(1, n // 4), random_starts=k, lagrangian_variants=(),
                   sampler=make_sampler({"name": "glocal", "l": 0.8, "u": 1.2, "sigma": 0.15}))
t0 = time.time()
ds = build_dataset(spec, cache_dir=sys.argv[4] if len(sys.argv) > 4 else "runs/measure-label-starts", n_jobs=2)
sol, smp = ds.solutions, ds.samples
nb = ds.n_branches
out = {"case": net.name, "n": n, "k": k, "key": spec.key(), "time_s": round(time.time() - t0, 1), "n_nominal": nb,
       "status": smp.status.value_counts().to_dict()}
for upto in ["nominal", "flat"] + [f"random{i}" for i in range(k)]:
    last = nb if upto == "nominal" else nb + 1 + (0 if upto == "flat" else int(upto[6:]) + 1)
    found = sol[(sol.branch < last) & (sol.status == "ok")].groupby("sample").size().reindex(smp["sample"], fill_value=0)
    out[f"mean_optima_upto_{upto}"] = float(found.mean())
    out[f"samples_2plus_upto_{upto}"] = int((found >= 2).sum())
new_by_extra = sol[(sol.branch >= nb) & (sol.status == "ok")].groupby("attempt").size().to_dict()
out["new_optima_by_extra_start"] = new_by_extra
print(json.dumps(out))
