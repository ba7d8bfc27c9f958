"""The probes of README's "Bad input and faults" table (issue 18), run as a user runs them: each
through its console script's target in a fresh process and a fresh folder, timed, with what the
user sees (exit status, stderr's line count and first line, a traceback or not, a dataset folder
made or not).  Writes ``benchmarks/RESULTS_bad_input.md``.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/probes_bad_input.py [--slow] [--only NAME ...]

``--slow`` adds the probes that build a dataset first (a sweep with a failing job, the WB2
``lagrangian_relabel`` run; the latter needs ``$ACOPFBENCH_CASES``, default ``../shared/cases``).
The settings probes run on the 118-bus case with an empty dataset cache: their time is the time
to the error (target under 10 s).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CASES = REPO / "acopfbench" / "grid" / "cases"
SHARED = Path(os.environ.get("ACOPFBENCH_CASES", REPO.parent / "shared" / "cases"))
TARGETS = {"acopfbench": "acopfbench.app.main:cli", "acopfbench-solve": "acopfbench.app.solve:main",
           "acopfbench-discover": "acopfbench.app.discover:main",
           "acopfbench-build-data": "acopfbench.app.build_data:main", "acopfbench-report": "acopfbench.app.report:main",
           "acopfbench-export": "acopfbench.app.export:main"}

#: name -> (base case, statements appended) of the probe files
FILES = {
    "base_abc.m": ("case39.m", None), "base_vec.m": ("case39.m", "mpc.baseMVA = [1 2];"),
    "branch5.m": ("case39.m", "mpc.branch = 5;"), "bus_shape.m": ("case39.m", "mpc.bus = [1 2 3];"),
    "ncost.m": ("case39.m", "mpc.gencost(1,4) = 1e15;"), "dup_bus.m": ("case39.m", "mpc.bus(5,1) = 2;"),
    "neg_rate.m": ("case22loop.m", "mpc.branch(1,6) = -50;"),
    "island_noref.m": ("case22loop.m", "mpc.branch([11 22],11) = 0;"),
    "island_noload_gen.m": ("case22loop.m", "mpc.branch([11 12],11) = 0;"),
    "case22loop.m": ("case22loop.m", "mpc.bus(:,3) = 0.5*mpc.bus(:,3);\nmpc.bus(:,4) = 0.5*mpc.bus(:,4);"),
}

S118 = ["case=118"]
#: name -> (console script, arguments; {d} is the probe's folder)
PROBES = {
    "baseMVA = 'abc'": ("acopfbench-solve", ["{d}/base_abc.m", "--json"]),
    "baseMVA = [1 2]": ("acopfbench-solve", ["{d}/base_vec.m", "--json"]),
    "mpc.branch = 5;": ("acopfbench-solve", ["{d}/branch5.m", "--json"]),
    "mpc.bus = [1 2 3];": ("acopfbench-solve", ["{d}/bus_shape.m", "--json"]),
    "NCOST = 1e15": ("acopfbench-solve", ["{d}/ncost.m", "--json"]),
    "duplicate bus id": ("acopfbench-solve", ["{d}/dup_bus.m", "--json"]),
    "RATE_A = -50 (case22loop)": ("acopfbench-solve", ["{d}/neg_rate.m", "--json"]),
    "island without reference bus": ("acopfbench-solve", ["{d}/island_noref.m", "--json"]),
    "island with load, no generator": ("acopfbench-discover", ["{d}/island_noload_gen.m", "--json"]),
    "case22loop.m in the working directory": ("acopfbench-solve", ["case22loop.m", "--json"]),
    "--seed -1": ("acopfbench-solve", ["22", "--seed", "-1"]),
    "seed=-1": ("acopfbench", S118 + ["seed=-1"]),
    "model.activation=rleu": ("acopfbench", S118 + ["model.activation=rleu"]),
    "model.lr=-1": ("acopfbench", S118 + ["model.lr=-1"]),
    "model.batch_size=0": ("acopfbench", S118 + ["model.batch_size=0"]),
    "model.device=cuda (CPU-only torch)": ("acopfbench", S118 + ["model.device=cuda"]),
    "model.max_epochs=0": ("acopfbench", S118 + ["model.max_epochs=0"]),
    "method.variant=foo": ("acopfbench", S118 + ["method.variant=foo"]),
    "+solver.ipopt.mu_stratgy=adaptive": ("acopfbench", S118 + ["+solver.ipopt.mu_stratgy=adaptive"]),
    "+solver.ipopt.tol=-1": ("acopfbench", S118 + ["+solver.ipopt.tol=-1"]),
    "++data.n_sampels=20": ("acopfbench", S118 + ["++data.n_sampels=20"]),
    "data.n_sample=20": ("acopfbench", S118 + ["data.n_sample=20"]),
    "build-data model.lr=-1": ("acopfbench-build-data", S118 + ["model.lr=-1"]),
    "report.level=1.5": ("acopfbench-report", ["report.level=1.5"]),
    "report.level=-0.5": ("acopfbench-report", ["report.level=-0.5"]),
}
#: issue 26's probes of the new doors (modifications, cache folders, stores, exports)
BUS_IDS = ",".join(str(b) for b in range(1000, 21000))
PROBES.update({
    "modify rate: 0": ("acopfbench-solve", ["22", "--modify", "[{rate: 0}]"]),
    "modify load: 1e-3 (YAML 1.2 number)": ("acopfbench-solve", ["22", "--modify", "[{load: 1e-3}]", "--json"]),
    "--modify load (a word, not a list)": ("acopfbench-solve", ["22", "--modify", "load"]),
    "20 000 unknown bus ids": ("acopfbench-solve", ["22", "--modify", f"[{{load: 1.0, buses: [{BUS_IDS}]}}]"]),
    "case file with a UTF-8 BOM": ("acopfbench-solve", ["{d}/bom.m", "--json"]),
    "modify=[{load: abc}] on a run": ("acopfbench", ["case=22", "modify=[{load: abc}]"]),
    "cache folder under a file": ("acopfbench-build-data", ["case=22", "data.n_samples=20", "data.cache_dir={d}/afile/sub"]),
    "cache folder name too long": ("acopfbench-build-data", ["case=22", "data.n_samples=20",
                                                             "data.cache_dir={d}/" + "x" * 300]),
    "report on a 0-byte store": ("acopfbench-report", ["tracking.uri=sqlite:///{d}/empty.db"]),
    "store path is a folder (report)": ("acopfbench-report", ["tracking.uri=sqlite:///{d}"]),
})

SLOW = {
    "sweep case=22,nope": ("acopfbench", ["-m", "case=22,nope", "data.n_samples=40", "data.certificate=false",
                                          "model.max_epochs=3"]),
    "lagrangian_relabel on WB2, local_frac=1": ("acopfbench", [f"case={SHARED / 'bukhsh' / 'WB2.m'}",
                                                               "method=lagrangian_relabel", "local_frac=1",
                                                               "data.n_samples=60", "model.max_epochs=5"]),
}


def write_files(d: Path) -> None:
    for name, (base, extra) in FILES.items():
        text = (CASES / base).read_text()
        if name == "base_abc.m":
            text = text.replace("mpc.baseMVA = 100;", "mpc.baseMVA = 'abc';")
        (d / name).write_text(text + ("\n" + extra + "\n" if extra else ""))
    (d / "bom.m").write_bytes(b"\xef\xbb\xbf" + (CASES / "case22loop.m").read_bytes())  # a Windows editor's BOM
    (d / "afile").write_text("a file where a folder is asked for\n")
    (d / "empty.db").write_bytes(b"")


def _short(line: str, n: int = 400) -> str:
    """A first line as the table shows it: at most ``n`` characters (the full length has its own column)."""
    return line if len(line) <= n else line[:n] + f" ... [{len(line)} characters]"


def run_probe(name: str, script: str, args: list[str], root: Path) -> dict:
    d = root / f"p{len(list(root.iterdir()))}"
    d.mkdir()
    write_files(d)
    args = [a.replace("{d}", str(d)) for a in args]
    if script != "acopfbench-solve" and script != "acopfbench-discover":
        if not any(a.startswith("tracking.uri=") for a in args):
            args += [f"tracking.uri=sqlite:///{d / 'mlflow.db'}"]
        if script == "acopfbench-report":
            args += [f"report.out_dir={d / 'report'}"]
        else:
            args += ([] if any(a.startswith("data.cache_dir=") for a in args) else [f"data.cache_dir={d / 'datasets'}"])
            args += [f"hydra.run.dir={d / 'run'}",
                     f"hydra.sweep.dir={d / 'sweep'}"]
    module, fn = TARGETS[script].split(":")
    code = f"import sys; sys.argv[0] = {script!r}; from {module} import {fn}; sys.exit({fn}())"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    env.pop("HYDRA_FULL_ERROR", None)
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", code, *args], cwd=d, env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    shown = [a if len(a) <= 80 else a[:60] + "...]" for a in args[:4]]
    row = {"probe": name, "command": f"{script} {' '.join(a.replace(str(d) + '/', '') for a in shown)}",
           "exit": p.returncode, "stderr_lines": len(lines), "traceback": "Traceback" in p.stderr,
           "first_line": _short((lines[0] if lines else "").replace(str(d) + "/", "")),
           "line_chars": max((len(ln) for ln in lines), default=0),
           "dataset_built": (d / "datasets").exists() and any((d / "datasets").iterdir()),
           "seconds": round(seconds, 1)}
    if p.stdout.strip().startswith("{"):
        out = json.loads(p.stdout, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))
        row["first_line"] += f"  [stdout: status {out.get('status')}, objective {out.get('objective')}]"
    if (d / "sweep" / "summary.csv").exists():
        with open(d / "sweep" / "summary.csv") as f:
            row["first_line"] = lines[-1].replace(str(d) + "/", "") + "  [summary.csv: " + ", ".join(
                f"{r['case']} {r['status']}" for r in csv.DictReader(f)) + "]"
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--slow", action="store_true")
    ap.add_argument("--only", nargs="*")
    args = ap.parse_args()
    probes = {**PROBES, **(SLOW if args.slow else {})}
    if args.only:
        probes = {k: v for k, v in probes.items() if k in args.only}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, (script, argv) in probes.items():
            rows.append(run_probe(name, script, argv, Path(tmp)))
            r = rows[-1]
            print(f"{name}: exit {r['exit']}, {r['stderr_lines']} line(s), {r['seconds']} s: {r['first_line'][:160]}",
                  flush=True)
    load = os.getloadavg()[0]
    out = ["# Bad input probes (`benchmarks/probes_bad_input.py`)", "",
           f"{platform.node()}, {os.cpu_count()} cores, 1-minute load average {load:.1f} at the end, "
           f"{time.strftime('%Y-%m-%d')}; `{' '.join(['benchmarks/probes_bad_input.py'] + sys.argv[1:])}`", "",
           "| probe | command | exit | stderr lines | longest line [chars] | traceback | dataset built | time [s] | "
           "first line on stderr |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['probe']} | `{r['command']}` | {r['exit']} | {r['stderr_lines']} | {r['line_chars']} | "
                   f"{'yes' if r['traceback'] else 'no'} | {'yes' if r['dataset_built'] else 'no'} | {r['seconds']} | "
                   f"`{r['first_line'].replace('|', '/')}` |")
    (REPO / "benchmarks" / "RESULTS_bad_input.md").write_text("\n".join(out) + "\n")
    print("\n".join(out))


if __name__ == "__main__":
    main()
