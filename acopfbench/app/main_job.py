"""The main job (``make run``): the 22-bus experiment at reduced size, end to end, then the report.

Runs the sweep ``method=lagrangian,baker2020 local_frac=0.0,0.5,1.0`` on the 22-bus network with
400 samples (a Hydra multirun: one MLflow parent run, six children), then regenerates the figures
from that sweep, and prints where the results, the figures and the MLflow UI command are.
"""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

from acopfbench.core.threads import one_thread_env, one_thread_per_process

SWEEP = ["method=lagrangian,baker2020", "case=22", "local_frac=0.0,0.5,1.0", "data.n_samples=400"]


def main(argv: list[str] | None = None) -> int:
    one_thread_per_process()  # before casadi, numpy or torch is loaded (acopfbench.core.threads)
    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__.strip() + "\n\nusage: python -m acopfbench.main_job [key=value ...]: more sweep overrides")
        return 0
    env = one_thread_env()
    stamp = time.strftime("%Y-%m-%d_%H-%M-%S")
    sweep_dir = Path("runs") / "main_job" / stamp
    out_dir = sweep_dir / "report"
    t0 = time.perf_counter()
    print(f"[main job] 1/2 sweep on the 22-bus network: {' '.join(SWEEP + argv)}", flush=True)
    cmd = [sys.executable, "-m", "acopfbench", "-m", *SWEEP, f"hydra.sweep.dir={sweep_dir}", *argv]
    rc = subprocess.call(cmd, env=env)
    if rc != 0:
        print(f"[main job] the sweep failed (exit {rc})", file=sys.stderr)
        return rc
    parent = (sweep_dir / "mlflow_parent_run_id")
    print("[main job] 2/2 report from the tracked runs", flush=True)
    rep = [sys.executable, "-m", "acopfbench.report", f"report.out_dir={out_dir}"]
    if parent.exists():
        run_id = parent.read_text().strip()
        if not re.fullmatch(r"[0-9a-f]{32}", run_id):  # an MLflow run id; anything else never reaches the report
            print(f"[main job] error: {parent} holds {run_id[:80]!r}, not an MLflow run id (32 hex digits)",
                  file=sys.stderr)
            return 2
        rep.append(f"report.sweep={run_id}")
    rc = subprocess.call(rep, env=env)
    if rc != 0:
        return rc
    print(f"\n[main job] done in {time.perf_counter() - t0:.0f} s")
    print(f"  per-run results (metrics.json, instances.parquet): {sweep_dir}/<job>/")
    print(f"  figures and REPORT.md:                             {out_dir}/")
    print("  MLflow UI:  .venv/bin/mlflow ui --backend-store-uri sqlite:///runs/mlflow.db  (http://127.0.0.1:5000)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
