"""The probes of README's "Bad input and faults" table (issue 18), run as a user runs them: each
through its console script's target in a fresh process and a fresh folder, timed, with what the
user sees (exit status, stderr's line count and first line, a traceback or not, a dataset folder
made or not).  Writes ``benchmarks/RESULTS_bad_input.md``.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/probes_bad_input.py [--slow] [--only NAME ...]

The prepared probes (an export made once and copied, forged or refused; the test plugin
``acopfbench-broken`` on PYTHONPATH) run by default. ``--slow`` adds the probes that build a dataset first (a sweep with a failing job, the WB2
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

#: Probes that need a prepared folder (an export, a plugin): name -> (script, arguments, setup);
#: ``setup(d, root)`` prepares the probe folder ``d``; ``{export}`` is the shared 22-bus export.
PREPARED = {}


def _shared_export(root: Path) -> Path:
    """A 22-bus export (60 loads) made once per probe session, for the probes to copy and alter."""
    out = root / "export22"
    if not out.exists():
        env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
        subprocess.run([sys.executable, "-c", "import sys; from acopfbench.app.export import main; sys.exit(main())",
                        "case=22", "data.n_samples=60", f"data.cache_dir={root / 'datasets-shared'}",
                        f"export.dir={out}", f"hydra.run.dir={root / 'export-run'}"], env=env, check=True,
                       capture_output=True)
    return out


def _copy_export(d: Path, root: Path, name: str = "ds") -> Path:
    import shutil
    dst = d / name
    shutil.copytree(_shared_export(root), dst)
    return dst


def _resum(folder: Path) -> None:
    """Recompute SHA256SUMS (as a careless forger would), nothing else."""
    import hashlib
    files = sorted(p for p in folder.rglob("*") if p.is_file() and p.name != "SHA256SUMS")
    (folder / "SHA256SUMS").write_text("".join(f"{hashlib.sha256(p.read_bytes()).hexdigest()}  "
                                               f"{p.relative_to(folder).as_posix()}\n" for p in files))


def _forge_pd(d: Path, root: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq
    folder = _copy_export(d, root)
    f = sorted((folder / "samples").glob("train-*.parquet"))[0]
    t = pq.read_table(f)
    df = t.to_pandas()
    df.at[0, "pd"] = df.at[0, "pd"] * 1.5
    pq.write_table(pa.Table.from_pandas(df, schema=t.schema, preserve_index=False), f)
    _resum(folder)


def _notes_folder(d: Path, root: Path) -> None:
    (d / "mine").mkdir()
    (d / "mine" / "notes.txt").write_text("my notes\n")
    (d / "mine" / "SHA256SUMS").write_text("0" * 64 + "  release.tar\n")


def _plugin(d: Path, root: Path) -> None:
    import ast
    sys.path.insert(0, str(REPO))
    from tests.conftest import BROKEN_PLUGIN, fake_install
    src = (BROKEN_PLUGIN / "__init__.py").read_text()
    eps = ast.literal_eval(src.split("ENTRY_POINTS = ", 1)[1].strip())
    fake_install(d / "plugin", "acopfbench-broken", "0.3.0", BROKEN_PLUGIN,
                 {k: f"acopfbench_broken:{v}" for k, v in eps.items()})


PREPARED.update({
    "export into a folder with notes.txt and its own SHA256SUMS": (
        "acopfbench-export", ["case=22", "data.n_samples=60", "export.dir={d}/mine"], _notes_folder),
    "case=39 with a case22loop export": ("acopfbench", ["case=39", "data.source={d}/ds"], _copy_export),
    "data.source a file": ("acopfbench", ["data.source={d}/ds/dataset.json"], _copy_export),
    "data.source_sha256 of another folder": ("acopfbench", ["data.source={d}/ds", "data.source_sha256=" + "0" * 64],
                                             _copy_export),
    "one pd x1.5, SHA256SUMS recomputed": ("acopfbench", ["method=flat", "data.source={d}/ds"], _forge_pd),
    "check_labels.py on that folder": ("python", ["{d}/ds/check_labels.py", "{d}/ds"], _forge_pd),
    "method.timeout_s=0": ("acopfbench", ["case=118", "method.timeout_s=0"], None),
    "a plugin whose fit calls sys.exit(0)": ("acopfbench", ["method=exits", "case=22", "data.n_samples=40",
                                                            "data.certificate=false"], _plugin),
    "sweep exits,flat": ("acopfbench", ["-m", "method=exits,flat", "case=22", "data.n_samples=40",
                                        "data.certificate=false"], _plugin),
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


def run_probe(name: str, script: str, args: list[str], root: Path, setup=None) -> dict:
    d = root / f"p{len(list(root.iterdir()))}"
    d.mkdir()
    write_files(d)
    if setup is not None:
        setup(d, root)
    args = [a.replace("{d}", str(d)) for a in args]
    if script not in ("acopfbench-solve", "acopfbench-discover", "python"):
        if not any(a.startswith("tracking.uri=") for a in args):
            args += [f"tracking.uri=sqlite:///{d / 'mlflow.db'}"]
        if script == "acopfbench-report":
            args += [f"report.out_dir={d / 'report'}"]
        else:
            args += ([] if any(a.startswith("data.cache_dir=") for a in args) else [f"data.cache_dir={d / 'datasets'}"])
            args += [f"hydra.run.dir={d / 'run'}",
                     f"hydra.sweep.dir={d / 'sweep'}"]
    env = {**os.environ, "OMP_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join([str(REPO)] + ([str(d / "plugin")] if (d / "plugin").exists() else []))}
    env.pop("HYDRA_FULL_ERROR", None)
    if script == "python":
        argv = [sys.executable, *args]
    else:
        module, fn = TARGETS[script].split(":")
        code = f"import sys; sys.argv[0] = {script!r}; from {module} import {fn}; sys.exit({fn}())"
        argv = [sys.executable, "-c", code, *args]
    t0 = time.perf_counter()
    p = subprocess.run(argv, cwd=d, env=env, capture_output=True, text=True)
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
                f"{r['case']} {r.get('method', '')} {r['status']}".replace("  ", " ") for r in csv.DictReader(f)) + "]"
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--slow", action="store_true")
    ap.add_argument("--only", nargs="*")
    args = ap.parse_args()
    probes = {**{k: (*v, None) for k, v in PROBES.items()}, **PREPARED,
              **({k: (*v, None) for k, v in SLOW.items()} if args.slow else {})}
    if args.only:
        probes = {k: v for k, v in probes.items() if k in args.only}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, (script, argv, setup) in probes.items():
            rows.append(run_probe(name, script, argv, Path(tmp), setup))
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
