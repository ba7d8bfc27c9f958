"""Check an exported dataset folder the way its users will read it, without acopfbench: in fresh
virtual environments, one with only ``datasets``, ``pyarrow`` and ``pandas``, one with only
``mlcroissant[parquet]``.

    python benchmarks/check_export_consumers.py FOLDER [--venvs DIR] [--python python3]

Creates the two venvs under ``DIR`` (default: a temporary folder; reused when present, so a
second run is quick) from PyPI, then

1. ``datasets.load_dataset(FOLDER, table)`` for every table: each split's row count must equal
   the card's ``dataset_info`` ``num_examples``; ``pandas.read_parquet`` must read every Parquet
   file; neither acopfbench nor casadi may be importable or imported (``python -I``);
2. ``mlcroissant validate --jsonld croissant.json`` must exit 0 and ``mlcroissant load ...
   --record_set solutions --num_records 5`` must print 5 records.

Prints what each step found; exit status 1 when a check fails.  (A slow test runs it where
``$ACOPFBENCH_CONSUMER_VENVS`` names the venvs' folder: tests/test_export_consumers.py.)
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

VENVS = {"datasets": ["datasets", "pyarrow", "pandas"], "croissant": ["mlcroissant[parquet]"]}

DATASETS_CHECK = r"""
import importlib.util, json, sys
from pathlib import Path
import datasets, pandas as pd, yaml
root = Path(sys.argv[1])
card = yaml.safe_load((root / "README.md").read_text().split("---\n", 2)[1])
out = {"datasets": datasets.__version__, "tables": {}, "parquet": {}}
for info in card["dataset_info"]:
    d = datasets.load_dataset(str(root), info["config_name"])
    got = {k: v.num_rows for k, v in d.items()}
    want = {s["name"]: s["num_examples"] for s in info["splits"]}
    out["tables"][info["config_name"]] = {"rows": got, "card": want, "ok": got == want}
for p in sorted(root.rglob("*.parquet")):
    out["parquet"][p.relative_to(root).as_posix()] = list(pd.read_parquet(p).shape)
out["acopfbench_or_casadi_loaded"] = sorted(m for m in sys.modules if m.split(".")[0] in ("acopfbench", "casadi"))
out["acopfbench_or_casadi_importable"] = [m for m in ("acopfbench", "casadi") if importlib.util.find_spec(m)]
print(json.dumps(out))
"""


def venv(where: Path, name: str, python: str) -> Path:
    """The venv ``where/name`` with :data:`VENVS` ``[name]`` installed (created when absent)."""
    path = where / name
    py = path / "bin" / "python"
    if not py.exists():
        subprocess.run([python, "-m", "venv", str(path)], check=True)
        subprocess.run([str(py), "-m", "pip", "install", "-q", *VENVS[name]], check=True)
    return py


def check_datasets(py: Path, folder: Path) -> bool:
    with tempfile.TemporaryDirectory(prefix="hf-home-") as home:  # a fresh datasets cache, no network
        p = subprocess.run([str(py), "-I", "-c", DATASETS_CHECK, str(folder)], capture_output=True, text=True,
                           env={"HF_DATASETS_OFFLINE": "1", "HF_HOME": home, "PATH": "/usr/bin:/bin"})
    if p.returncode:
        print(p.stderr[-3000:])
        return False
    out = json.loads(p.stdout.strip().splitlines()[-1])
    print(f"datasets {out['datasets']}:")
    for t, r in out["tables"].items():
        print(f"  load_dataset(folder, {t!r}): {r['rows']} (card: {r['card']}) {'ok' if r['ok'] else 'MISMATCH'}")
    print(f"  pandas.read_parquet: {len(out['parquet'])} files, shapes {out['parquet']}")
    print(f"  acopfbench/casadi imported: {out['acopfbench_or_casadi_loaded'] or 'none'}; importable: "
          f"{out['acopfbench_or_casadi_importable'] or 'none'}")
    return (all(r["ok"] for r in out["tables"].values()) and not out["acopfbench_or_casadi_loaded"]
            and not out["acopfbench_or_casadi_importable"])


def check_croissant(py: Path, folder: Path) -> bool:
    cli = py.parent / "mlcroissant"
    v = subprocess.run([str(cli), "validate", "--jsonld", "croissant.json"], cwd=folder, capture_output=True, text=True)
    print(f"mlcroissant validate --jsonld croissant.json: exit {v.returncode}")
    load = subprocess.run([str(cli), "load", "--jsonld", "croissant.json", "--record_set", "solutions",
                           "--num_records", "5"], cwd=folder, capture_output=True, text=True)
    records = [ln for ln in load.stdout.splitlines() if ln.startswith("{")]
    print(f"mlcroissant load --jsonld croissant.json --record_set solutions --num_records 5: exit {load.returncode}, "
          f"{len(records)} records printed")
    if records:
        first = records[0]
        print(f"  first record: {first[:160]}...")
    if v.returncode or load.returncode:
        print((v.stderr + load.stderr)[-3000:])
    return v.returncode == 0 and load.returncode == 0 and len(records) == 5


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--venvs", type=Path, default=None, help="where the two venvs live (created when absent)")
    ap.add_argument("--python", default="python3", help="the interpreter the venvs are made from")
    args = ap.parse_args(argv)
    folder = args.folder.resolve()
    where = args.venvs or Path(tempfile.mkdtemp(prefix="acopfbench-consumers-"))
    where.mkdir(parents=True, exist_ok=True)
    ok = check_datasets(venv(where, "datasets", args.python), folder)
    ok = check_croissant(venv(where, "croissant", args.python), folder) and ok
    print("all checks passed" if ok else "a check FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
