"""Every network of the shared case folders, end to end: a run completes or stops with a clear message.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/smoke_cases.py [--cases-dir ../shared/cases]
        [--folders bukhsh bukhsh/base_matpower bukhsh/nesta pglib] [--n 50] [--timeout 1200]

For each ``.m`` file it runs, in a fresh process, ``python -m acopfbench method=flat case=FILE
data.n_samples=N tracking.enabled=false`` (discovery at nominal load, the labelled dataset with
its SOC certificates, the flat start on the test loads with the paired baselines) and sorts the
outcome into

- ``completed``: exit 0 and a ``metrics.json``;
- ``clear error``: exit 2 and exactly one line on stderr, no traceback (an input the suite refuses,
  e.g. a network with a single optimum asked for local labels, or every sample infeasible);
- ``crash``: anything else (a traceback, a timeout): a bug to fix.

Results are appended to ``runs/smoke/results.jsonl`` as each network finishes, so an interrupted
sweep resumes where it stopped (``--fresh`` starts again); the table is written to
``benchmarks/RESULTS_smoke_cases.md`` with the machine and the command.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "runs" / "smoke"


def classify(rc: int | None, stderr: str, metrics: Path) -> str:
    if rc == 0 and metrics.exists():
        return "completed"
    lines = [ln for ln in stderr.strip().splitlines() if ln.strip()]
    if rc == 2 and len(lines) == 1 and "Traceback" not in stderr:
        return "clear error"
    return "crash"


def run_one(path: Path, n: int, timeout: float) -> dict:
    run_dir = OUT / "runs" / path.stem
    cmd = [sys.executable, "-m", "acopfbench", "method=flat", f"case={path}", f"data.n_samples={n}",
           "tracking.enabled=false", f"data.cache_dir={OUT / 'datasets'}", f"hydra.run.dir={run_dir}"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=REPO, env=env)
        rc, stderr = p.returncode, p.stderr
    except subprocess.TimeoutExpired as exc:
        rc, stderr = None, f"timeout after {timeout:.0f} s\n{(exc.stderr or b'')[-2000:]!r}"
    wall = time.perf_counter() - t0
    metrics = run_dir / "metrics.json"
    row = {"file": str(path.relative_to(path.parents[1])) if len(path.parents) > 1 else path.name,
           "case": path.stem, "rc": rc, "outcome": classify(rc, stderr, metrics), "wall_s": round(wall, 1)}
    if metrics.exists():
        m = json.loads(metrics.read_text())
        row.update({k: m.get(k) for k in ("global_rate", "convergence_rate", "cost_ratio_mean", "dataset_branches",
                                          "dataset_certified_share", "n_train")})
    else:
        lines = [ln for ln in stderr.strip().splitlines() if ln.strip()]
        row["message"] = (lines[-1] if lines else "")[:300]
    return row


def write_table(rows: list[dict], argv: list[str]) -> Path:
    from acopfbench.tracking.provenance import cpu_model
    cpu = cpu_model()
    out = REPO / "benchmarks" / "RESULTS_smoke_cases.md"
    head = ["# Every shared network end to end (`method=flat`)", "",
            f"Command: `OMP_NUM_THREADS=1 .venv/bin/python benchmarks/smoke_cases.py {' '.join(argv)}`  ",
            f"Machine: {cpu}, {os.cpu_count()} cores, {time.strftime('%Y-%m-%d')}.", "",
            "| file | outcome | wall [s] | branches | certified share | flat global rate | message |",
            "|---|---|---|---|---|---|---|"]

    def fmt(v, spec="{:.3f}"):
        return "-" if v is None else (spec.format(v) if isinstance(v, float) else str(v))

    body = [f"| {r['file']} | {r['outcome']} | {r['wall_s']:.0f} | {fmt(r.get('dataset_branches'), '{:.0f}')} | "
            f"{fmt(r.get('dataset_certified_share'))} | {fmt(r.get('global_rate'))} | "
            f"{(r.get('message') or '').replace('|', '/')} |" for r in rows]
    counts = {k: sum(r["outcome"] == k for r in rows) for k in ("completed", "clear error", "crash", "not run yet")}
    tail = ["", f"{len(rows)} networks: {counts['completed']} completed, {counts['clear error']} clear errors, "
                f"{counts['crash']} crashes, {counts['not run yet']} not run yet (rerun the command: it resumes)."]
    out.write_text("\n".join(head + body + tail) + "\n")
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases-dir", default=str(REPO.parent / "shared" / "cases"))
    ap.add_argument("--folders", nargs="+", default=["bukhsh", "bukhsh/base_matpower", "bukhsh/nesta", "pglib"])
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--timeout", type=float, default=1200)
    ap.add_argument("--fresh", action="store_true", help="forget earlier results")
    ap.add_argument("--table-only", action="store_true",
                    help="write the table from the results so far (the rest listed as not run yet)")
    args = ap.parse_args(argv)
    OUT.mkdir(parents=True, exist_ok=True)
    log = OUT / "results.jsonl"
    if args.fresh and log.exists():
        log.unlink()
    done = {}
    if log.exists():
        for line in log.read_text().splitlines():
            r = json.loads(line)
            done[r["file"]] = r
    files = [p for f in args.folders for p in sorted((Path(args.cases_dir) / f).glob("*.m"))]
    if not files:
        print(f"no .m files under {args.cases_dir} ({', '.join(args.folders)})", file=sys.stderr)
        return 2
    rows = []
    for k, path in enumerate(files):
        key = str(path.relative_to(path.parents[1]))
        if key in done:
            rows.append(done[key])
            continue
        if args.table_only:
            rows.append({"file": key, "case": path.stem, "rc": None, "outcome": "not run yet", "wall_s": 0.0})
            continue
        row = run_one(path, args.n, args.timeout)
        with log.open("a") as fh:
            fh.write(json.dumps(row) + "\n")
        rows.append(row)
        print(f"[{k + 1}/{len(files)}] {key}: {row['outcome']} in {row['wall_s']:.0f} s"
              + (f" ({row.get('message')})" if row.get("message") else ""), flush=True)
    print(f"table: {write_table(rows, [a for a in argv if a != '--table-only'])}")
    return 0 if not any(r["outcome"] == "crash" for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
