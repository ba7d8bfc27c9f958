"""Check an N-1 export from its files alone (pandas and pyarrow, no acopfbench): every sample has
exactly one branch out of service beyond the network file's own out-of-service rows, and the
network stays connected (no island) with that branch out.

    python benchmarks/check_n1_export.py EXPORT_DIR

The branch endpoints come from the export's graph view (graph/ac_line.parquet and
graph/transformer.parquet: file_row, from_bus, to_bus; graph/bus.parquet: the buses); each sample's
statuses from samples/*.parquet (br_status, one entry per row of the network file's branch table).
Prints one line per finding and a summary; exits 1 on any sample that breaks the rule."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd


def components(n: int, edges: np.ndarray) -> int:
    """Number of connected components of ``n`` nodes joined by ``edges`` (rows of two node indices)."""
    parent = np.arange(n)

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    k = n
    for a, b in edges:
        ra, rb = find(int(a)), find(int(b))
        if ra != rb:
            parent[ra] = rb
            k -= 1
    return k


def main(root: str) -> int:
    root = Path(root)
    buses = pd.read_parquet(root / "graph" / "bus.parquet")
    br = pd.concat([pd.read_parquet(root / "graph" / f) for f in ("ac_line.parquet", "transformer.parquet")],
                   ignore_index=True).sort_values("file_row")
    samples = pd.concat([pd.read_parquet(p) for p in sorted((root / "samples").glob("*.parquet"))],
                        ignore_index=True)
    status = np.stack(samples["br_status"].to_numpy()).astype(int)
    in_file = np.zeros(status.shape[1], int)
    in_file[br["file_row"].to_numpy()] = 1  # the graph view lists the file's in-service branches
    ends = np.full((status.shape[1], 2), -1)
    ends[br["file_row"].to_numpy()] = br[["from_bus", "to_bus"]].to_numpy()
    n_bus = len(buses)
    base = components(n_bus, ends[in_file == 1])
    bad = 0
    outs = []
    for i, (s, st) in enumerate(zip(samples["sample"], status)):
        out = np.flatnonzero((in_file == 1) & (st == 0))
        extra = np.flatnonzero((in_file == 0) & (st == 1))
        k = components(n_bus, ends[(in_file == 1) & (st == 1)])
        if len(out) != 1 or len(extra) or k != base:
            bad += 1
            print(f"sample {s}: {len(out)} branch(es) out {out.tolist()}, {len(extra)} out-of-file rows in service, "
                  f"{k} component(s) (intact {base})")
        outs.extend(out.tolist())
    st_counts = samples["status"].value_counts().to_dict() if "status" in samples else {}
    print(f"{root}: {len(samples)} samples, {bad} breaking the rule; {n_bus} buses, {int(in_file.sum())} branches "
          f"in service in the file, intact components {base}; {len(set(outs))} distinct branches out; "
          f"statuses {st_counts}")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1]))
