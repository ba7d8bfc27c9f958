"""Time to record N files in a dataset folder's manifest (``DatasetStore._record``: one journal
line per file, folded into manifest.json as the journal grows; ``acopfbench/data/manifest.py``),
then to read and verify every entry back, and to compact.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_manifest.py [--n 3000] [--reps 3]

The file contents are not written (only their entries): this times the manifest alone, the cost
that grew quadratically when each record rewrote the whole manifest (3000 files: 132 s).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import statistics
import tempfile
import time
from pathlib import Path

from acopfbench.data.store import DatasetStore


def once(n: int) -> dict:
    with tempfile.TemporaryDirectory() as d:
        store = DatasetStore(Path(d))
        entries = {f"shard-{k:05d}.samples.parquet": {"sha256": hashlib.sha256(str(k).encode()).hexdigest(),
                                                      "bytes": 1000 + k} for k in range(n)}
        t0, c0 = time.perf_counter(), time.process_time()
        for name, entry in entries.items():
            store._record(name, entry)
            store.manifest().get(name)  # a build reads the manifest between writes too
        t_record, c_record = time.perf_counter() - t0, time.process_time() - c0
        t0 = time.perf_counter()
        store.compact_manifest()
        t_compact = time.perf_counter() - t0
        t0 = time.perf_counter()
        fresh = DatasetStore(Path(d)).manifest()
        t_read = time.perf_counter() - t0
        assert fresh == entries, "the manifest lost or changed an entry"
        return {"record_s": t_record, "record_cpu_s": c_record, "compact_s": t_compact, "read_s": t_read}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[1000, 3000, 10000])
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()
    print(f"1-minute load average {os.getloadavg()[0]:.1f} at the start, {os.cpu_count()} cores")
    print("| files | record all, wall (median) [s] | CPU [s] | per file, wall [ms] | compact [s] | read back [s] |")
    print("|---|---|---|---|---|---|")
    for n in args.n:
        runs = [once(n) for _ in range(args.reps)]
        med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
        print(f"| {n} | {med['record_s']:.2f} | {med['record_cpu_s']:.2f} | {1e3 * med['record_s'] / n:.3f} | "
              f"{med['compact_s']:.3f} | {med['read_s']:.3f} |", flush=True)


if __name__ == "__main__":
    main()
