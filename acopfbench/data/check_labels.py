"""Check an exported acopfbench dataset's files and label semantics from its files alone.

Shipped in every exported folder (``python check_labels.py`` there, or ``python check_labels.py
FOLDER [--sha256 DIGEST]``); needs only pandas (with a Parquet engine, pyarrow).  It checks:

1. the files (:func:`check_files`): ``SHA256SUMS`` lists every file but itself (and the scripts'
   bytecode), inside the folder (no absolute path, no ``..``, no symbolic link out of it), and every
   file has its listed SHA-256; with ``--sha256``, ``SHA256SUMS`` itself has that SHA-256 (the digest
   the exporter printed, given by a channel you trust); the digests ``dataset.json`` (``data_files``,
   ``network``), ``croissant.json`` and the card's contents (``README.md``) record agree with
   ``SHA256SUMS``; every Parquet file has the rows ``dataset.json`` records, each split its rows
   (``counts``) and files (``files_per_split``), the graph view its files and rows (``graph``);
2. at most one global label per sample, and the samples table agrees with it (``global_branch``,
   ``f_global``);
3. every local label is proved suboptimal: its objective is above its sample's global objective
   and ``suboptimality_at_least = (objective - f_global) / objective`` is > 0 and equals that ratio;
4. ``certified`` is exactly ``gap <= CERTIFIED_GAP``; ``status`` (where recorded) is ``ok`` exactly
   where a global label is, else ``infeasible`` or ``failed``, and ``n_optima`` counts the ``ok`` rows;
5. the summary table of ``README.md`` equals the one recomputed from the rows.

Prints ``ok`` and the summary (exit 0), else one line per problem naming file, row, sample and
branch (exit 1); a folder that cannot be checked at all: one line, exit 1.  Checksums inside the
folder prove its files are those its records were made for; a consistent rewrite of every record
is caught only by ``--sha256``.  (The exported copy adds :data:`SCRIPT_FOOTER`, which runs main.)
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import sys
from pathlib import Path, PurePosixPath

import pandas as pd

#: ``certified`` holds when ``gap = (f_global - lower_bound) / f_global <= CERTIFIED_GAP``.
CERTIFIED_GAP = 1e-4

SUMMARY_BEGIN = "<!-- summary: recomputed from the rows by check_labels.py -->"
SUMMARY_END = "<!-- end of summary -->"
SPLITS = ("train", "validation", "test", "no_global")
STATUSES = ("ok", "infeasible", "failed")  # a sample's status (labelled from every start)
RTOL = 1e-9

#: The columns the label checks read, per table, and the Parquet tables of an export.
REQUIRED = {"samples": ("sample", "split", "global_branch", "f_global"),
            "solutions": ("sample", "branch", "split", "label", "objective", "status"),
            "branches": ("branch", "objective")}
TABLES = tuple(REQUIRED)


class CheckStop(Exception):
    """A folder that cannot be checked any further (the message names the file)."""


def read_table(root: Path, table: str) -> pd.DataFrame:
    """Every Parquet file of ``table``, concatenated in file-name order, with ``at_file`` (the path in
    the folder) and ``at_row`` (the row within that file); :class:`CheckStop` when there is none, or
    one cannot be read or lacks a column the checks need."""
    parts = []
    for path in sorted((root / table).glob("*.parquet")):
        name = f"{table}/{path.name}"
        try:
            df = pd.read_parquet(path)
        except Exception as exc:  # any engine's error on bytes that are not Parquet
            raise CheckStop(f"{name}: not a readable Parquet file ({type(exc).__name__})") from None
        missing = [c for c in REQUIRED.get(table, ()) if c not in df.columns]
        if missing:
            raise CheckStop(f"{name}: no column {missing[0]!r}")
        parts.append(df.assign(at_file=name, at_row=range(len(df))))
    if not parts:
        raise CheckStop(f"{table}/: no Parquet files")
    return pd.concat(parts, ignore_index=True)


_fmt_share = lambda x: "nan" if pd.isna(x) else f"{x:.4f}"  # noqa: E731
_fmt_gap = lambda x: "nan" if pd.isna(x) else f"{x:.3e}"  # noqa: E731


def summary(samples: pd.DataFrame, solutions: pd.DataFrame, branches: pd.DataFrame) -> list[tuple[str, str]]:
    """The card's summary, recomputed from the rows: (quantity, value as the card prints it)."""
    n = len(samples)
    ok_per_sample = solutions[solutions.status == "ok"].groupby("sample").size()
    multi = ok_per_sample.reindex(samples["sample"], fill_value=0) >= 2
    rows = [("samples", str(n)), ("solutions (rows)", str(len(solutions))),
            ("optima at nominal load", str(len(branches))),
            ("share of loads with two or more optima", _fmt_share(multi.mean() if n else float("nan"))),
            ("samples with a global label", str(int((samples.global_branch >= 0).sum())))]
    rows += [(f"samples in {s}", str(int((samples.split == s).sum()))) for s in SPLITS]
    if "status" in samples:
        rows += [(f"samples {st}", str(int((samples.status == st).sum()))) for st in STATUSES]
    if "certified" in samples:
        gap = samples.gap.dropna()
        rows += [("certified share", _fmt_share(samples.certified.mean() if n else float("nan"))),
                 ("gap median", _fmt_gap(gap.median() if len(gap) else float("nan"))),
                 ("gap max", _fmt_gap(gap.max() if len(gap) else float("nan")))]
    return rows


def summary_markdown(rows: list[tuple[str, str]]) -> str:
    """The summary as the card's Markdown table, between its two marker comments."""
    lines = [SUMMARY_BEGIN, "", "| quantity | value |", "|---|---|", *(f"| {k} | {v} |" for k, v in rows)]
    return "\n".join(lines + ["", SUMMARY_END])


def card_summary(readme: str) -> list[tuple[str, str]]:
    """The summary table the card states (the rows between the markers)."""
    if SUMMARY_BEGIN not in readme or SUMMARY_END not in readme:
        return []
    block = readme.split(SUMMARY_BEGIN, 1)[1].split(SUMMARY_END, 1)[0]
    cells = [[c.strip() for c in ln.strip().strip("|").split("|")] for ln in block.splitlines() if ln.startswith("|")]
    return [(c[0], c[1]) for c in cells[2:] if len(c) == 2]


#: Python's bytecode of the shipped scripts (written where one imports them): not part of the export, allowed.
BYTECODE = re.compile(r"^__pycache__/(check_labels|load_graphs)\.[\w.-]+\.pyc$")
_SUMS_LINE = re.compile(r"^([0-9a-fA-F]{64}) [ *](.+)$")


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def inside(rel: str) -> bool:
    """Whether the recorded path ``rel`` stays inside the folder: relative, POSIX, no ``..``."""
    return bool(rel) and "\\" not in rel and not rel.startswith("/") and ".." not in PurePosixPath(rel).parts


def read_sums(root: Path, sha256: str | None = None) -> dict[str, str]:
    """``SHA256SUMS`` as path -> digest; :class:`CheckStop` when it is absent, not the ``sha256``
    pinned, or has a line that is not ``<64 hex digits>  <path inside the folder>``."""
    path = root / "SHA256SUMS"
    if path.is_symlink() or not path.is_file():
        raise CheckStop("no SHA256SUMS (or not a plain file), so the files cannot be verified")
    data = path.read_bytes()
    if sha256 is not None and hashlib.sha256(data).hexdigest() != sha256.strip().lower():
        raise CheckStop(f"SHA256SUMS: SHA-256 {hashlib.sha256(data).hexdigest()} differs from the pinned "
                        f"{sha256.strip().lower()}: not the folder that digest was published for")
    listed: dict[str, str] = {}
    for i, ln in enumerate(data.decode("utf-8", "replace").splitlines(), 1):
        if not ln.strip():
            continue
        m = _SUMS_LINE.match(ln)
        if not m:
            raise CheckStop(f"SHA256SUMS line {i}: not '<64 hex digits>  <path>'")
        if not inside(m.group(2)):
            raise CheckStop(f"SHA256SUMS line {i}: a path that is absolute or leaves the folder")
        if m.group(2) in listed:
            raise CheckStop(f"SHA256SUMS line {i}: a path listed twice")
        listed[m.group(2)] = m.group(1).lower()
    return listed


def folder_entries(root: Path) -> list[str]:
    """Every file under ``root`` (relative, POSIX); :class:`CheckStop` on a symbolic link that leads
    out of the folder or an entry that is not a plain file (never opened)."""
    real = os.path.realpath(root)
    out = []
    for top, dirs, names in os.walk(root):
        for n in sorted(dirs) + sorted(names):
            path = Path(top) / n
            rel = path.relative_to(root).as_posix()
            if path.is_symlink() and os.path.commonpath([real, os.path.realpath(path)]) != real:
                raise CheckStop(f"{rel}: a symbolic link that leads out of the folder")
            if n in names:
                if not path.is_file():
                    raise CheckStop(f"{rel}: not a plain file")
                out.append(rel)
    return sorted(out)


def parquet_rows(path: Path) -> int:
    """The rows of a Parquet file, from its metadata where pyarrow is the engine."""
    try:
        import pyarrow.parquet as pq
    except ImportError:
        return len(pd.read_parquet(path))
    return pq.ParquetFile(path).metadata.num_rows


def _json(root: Path, name: str) -> dict:
    try:
        doc = json.loads((root / name).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise CheckStop(f"{name}: not readable JSON ({type(exc).__name__})") from None
    if not isinstance(doc, dict):
        raise CheckStop(f"{name}: not a JSON object")
    return doc


def check_files(root: Path, sha256: str | None = None) -> list[str]:
    """Check 1 of the module docstring: one problem per line; :class:`CheckStop` for a folder that
    cannot be checked further (nothing but ``SHA256SUMS`` is read before every file is hashed)."""
    if not root.is_dir():
        raise CheckStop("not a folder")
    listed = read_sums(root, sha256)
    present = folder_entries(root)
    out = [f"{name}: not listed in SHA256SUMS" for name in present
           if name != "SHA256SUMS" and name not in listed and not BYTECODE.match(name)]
    for name, digest in sorted(listed.items()):
        path = root / name
        if not path.is_file():
            out.append(f"{name}: listed in SHA256SUMS but absent")
        elif sha256_file(path) != digest:
            out.append(f"{name}: SHA-256 differs from SHA256SUMS")
    if out:
        return out  # the records below are not to be trusted, nor parsed
    for name in ("dataset.json", "croissant.json"):
        if name not in listed:
            raise CheckStop(f"{name}: absent, so not an exported acopfbench dataset")
    info, doc = _json(root, "dataset.json"), _json(root, "croissant.json")
    parquet = sorted(n for n in listed if n.endswith(".parquet"))
    net = info.get("network") if isinstance(info.get("network"), dict) else {}
    net_file = net.get("file")
    if not isinstance(net_file, str) or not inside(net_file):
        out.append("dataset.json: its network file is not a path inside the folder")
    elif net_file not in listed:
        out.append(f"dataset.json: its network file {net_file} is not listed in SHA256SUMS")
    elif net.get("sha256") != listed[net_file]:
        out.append(f"{net_file}: SHA-256 differs between dataset.json (network) and SHA256SUMS")
    records = info["data_files"] if isinstance(info.get("data_files"), dict) else {}  # absent in old exports
    if records:
        out += _against(listed, parquet, {n: (r or {}).get("sha256") for n, r in records.items()},
                        "dataset.json (data_files)")
    out += _against(listed, parquet, {o.get("contentUrl"): o.get("sha256") for o in doc.get("distribution", [])
                                      if isinstance(o, dict) and o.get("@type") == "cr:FileObject"}, "croissant.json")
    card = root / "README.md"
    text = card.read_text(encoding="utf-8", errors="replace").split("## Contents", 1)[-1] if card.is_file() else ""
    rows = {m[1]: m[2] for m in map(_CARD_ROW.match, text.splitlines()) if m}
    out += _against(listed, ["dataset.json", *parquet], rows, "README.md (contents)", 16)
    return out + _check_layout(root, info, parquet, records)


_CARD_ROW = re.compile(r"^\| `([^`]+)` \| \d* \| \d+ \| `([0-9a-f]{16})\.\.\.` \|$")


def _against(listed: dict, required: list[str], digests: dict, what: str, n: int = 64) -> list[str]:
    """The digests a record holds (path -> SHA-256, or its first ``n`` hex digits) against
    ``SHA256SUMS``; every file of ``required`` must be in the record."""
    out = []
    for name in sorted(set(digests) | set(required)):
        if name not in digests:
            out.append(f"{name}: not recorded in {what}")
        elif name not in listed:
            out.append(f"{name}: recorded in {what} but not listed in SHA256SUMS")
        elif digests[name] != listed[name][:n]:
            out.append(f"{name}: SHA-256 differs between {what} and SHA256SUMS")
    return out


def _check_layout(root: Path, info: dict, parquet: list[str], records: dict) -> list[str]:
    """Every Parquet file has the rows ``dataset.json`` records; each table's splits their rows (``counts``) and
    files (``files_per_split``: ``<split>-0000k-of-0000N.parquet``), the graph view (``graph``) its files and rows."""
    out, rows_of = [], {}
    per_split: dict[str, dict[str, int]] = {t: {} for t in TABLES}
    for name in parquet:
        try:
            n = parquet_rows(root / name)
        except Exception as exc:
            out.append(f"{name}: not a readable Parquet file ({type(exc).__name__})")
            continue
        rec, rows_of[name] = records.get(name), n
        if isinstance(rec, dict) and "rows" in rec and rec["rows"] != n:
            out.append(f"{name}: {n} rows, dataset.json (data_files) records {rec['rows']}")
        table, _, file = name.partition("/")
        if table in per_split:
            split = file.split("-")[0]
            per_split[table][split] = per_split[table].get(split, 0) + n
    fps, counts = info.get("files_per_split"), info.get("counts")
    if not isinstance(fps, dict) or not isinstance(counts, dict):
        return out + ["dataset.json: no files_per_split or counts"]
    for t in TABLES:
        want = {f"{t}/{s}-{k:05d}-of-{n:05d}.parquet" for s, n in (fps.get(t) or {}).items()
                if isinstance(n, int) for k in range(n)}
        have = {n for n in parquet if n.startswith(f"{t}/")}
        out += [f"{n}: recorded in dataset.json (files_per_split) but absent" for n in sorted(want - have)]
        out += [f"{n}: not a file dataset.json records (files_per_split)" for n in sorted(have - want)]
        recorded = counts.get(t) or {}
        for s in sorted(set(recorded) | set(per_split[t])):
            if recorded.get(s) != per_split[t].get(s, 0):
                out.append(f"{t}/{s}: {per_split[t].get(s, 0)} rows, dataset.json (counts) records {recorded.get(s)}")
    n_samples = sum(per_split["samples"].values())
    for key, value in (("n_samples", info.get("n_samples")), ("counts.samples_total", counts.get("samples_total"))):
        if value != n_samples:
            out.append(f"dataset.json: {key} = {value}, the samples files hold {n_samples} rows")
    graph = info["graph"] if isinstance(info.get("graph"), dict) else {}
    files, rows = graph.get("files") or {}, graph.get("rows") or {}
    out += [f"{f}: {rows_of.get(f, 'absent, not')} rows, dataset.json (graph) records {rows.get(t)}"
            for t, f in sorted(files.items()) if rows_of.get(f) != rows.get(t)]
    return out + [f"{n}: not a file dataset.json records (graph)" for n in parquet
                  if n.startswith("graph/") and n not in set(files.values())]


def _where(r) -> str:
    return f"{r.at_file} row {r.at_row} (sample {r.sample}, branch {r.branch})"


def check_labels(samples: pd.DataFrame, solutions: pd.DataFrame) -> list[str]:
    """Checks 2 to 4 of the module docstring (a sample's status included)."""
    out = []
    glob = solutions[solutions.label == "global"]
    for s, n in glob.groupby("sample").size().items():
        if n > 1:
            rows = ", ".join(_where(r) for r in glob[glob["sample"] == s].itertuples())
            out.append(f"sample {s}: {n} global labels ({rows})")
    g = glob.drop_duplicates("sample").set_index("sample")
    for r in samples.itertuples():
        has = r.sample in g.index
        want = int(g.at[r.sample, "branch"]) if has else -1
        if int(r.global_branch) != want:
            out.append(f"{r.at_file} row {r.at_row} (sample {r.sample}): global_branch {r.global_branch}, "
                       f"its global row is branch {want}")
        elif has and abs(r.f_global - g.at[r.sample, "objective"]) > RTOL * abs(r.f_global):
            out.append(f"{r.at_file} row {r.at_row} (sample {r.sample}): f_global {r.f_global} differs from "
                       f"its global row's objective")
    for r in solutions[solutions.label == "local"].itertuples():
        fg = g.at[r.sample, "objective"] if r.sample in g.index else float("nan")
        if not r.objective > fg:
            out.append(f"{_where(r)}: local objective {r.objective:.6f} $/h is not above its sample's global "
                       f"{fg:.6f} $/h")
        if "suboptimality_at_least" in solutions:
            lo = r.suboptimality_at_least
            if not lo > 0:
                out.append(f"{_where(r)}: local label with suboptimality_at_least = {lo} (not > 0)")
            elif abs(lo - (r.objective - fg) / r.objective) > RTOL * max(1.0, abs(lo)):
                out.append(f"{_where(r)}: suboptimality_at_least = {lo} is not (objective - f_global) / objective")
    if "certified" in samples:
        want = samples.gap.le(CERTIFIED_GAP) & samples.gap.notna()
        for r in samples[samples.certified.astype(bool) != want].itertuples():
            out.append(f"{r.at_file} row {r.at_row} (sample {r.sample}): certified={r.certified} with gap {r.gap}")
    if "status" in samples:
        n_ok = solutions[solutions.status == "ok"].groupby("sample").size()
        for r in samples.itertuples():
            at, k = f"{r.at_file} row {r.at_row} (sample {r.sample})", int(n_ok.get(r.sample, 0))
            if r.status not in STATUSES or (r.status == "ok") != (r.global_branch >= 0):
                out.append(f"{at}: status {r.status!r} with global_branch {r.global_branch}")
            if "n_optima" in samples and int(r.n_optima) != k:
                out.append(f"{at}: n_optima {r.n_optima}, {k} solutions with status ok")
    return out


def check_rows(root: Path, samples: pd.DataFrame, solutions: pd.DataFrame,
               branches: pd.DataFrame) -> tuple[list[str], list[tuple[str, str]]]:
    """Checks 2 to 5 of the module docstring on the tables (as :func:`read_table` gives them):
    (problems, recomputed summary)."""
    problems = check_labels(samples, solutions)
    rows = summary(samples, solutions, branches)
    readme = root / "README.md"
    stated = card_summary(readme.read_text(encoding="utf-8")) if readme.is_file() else []
    if stated != rows:
        diff = [f"{k}: card {dict(stated).get(k, 'absent')}, rows {v}" for k, v in rows if dict(stated).get(k) != v]
        problems.append("README.md summary differs from the rows: " + ("; ".join(diff) or "other quantities"))
    return problems, rows


def check(root: Path, sha256: str | None = None) -> tuple[list[str], list[tuple[str, str]]]:
    """(problems, recomputed summary) of the exported folder ``root``; :class:`CheckStop` when it
    cannot be checked (``sha256``: the SHA-256 ``SHA256SUMS`` must have)."""
    problems = check_files(root, sha256)
    try:
        samples, solutions, branches = (read_table(root, t) for t in TABLES)
    except CheckStop as exc:
        if not problems:
            raise
        return problems + [str(exc)], []
    labels, rows = check_rows(root, samples, solutions, branches)
    return problems + labels, rows


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    sha256 = None
    if "--sha256" in args:
        i = args.index("--sha256")
        if i + 1 >= len(args):
            print("check_labels: --sha256 needs the SHA-256 of SHA256SUMS", file=sys.stderr)
            return 2
        sha256, _ = args.pop(i + 1), args.pop(i)
    root = Path(args[0]) if args else Path(__file__).resolve().parent
    try:
        problems, rows = check(root, sha256)
    except CheckStop as exc:
        print(f"check_labels: {root.name or root}: {exc}", file=sys.stderr)
        return 1
    if problems:
        print("\n".join([*problems, f"check_labels: {len(problems)} problem(s) in {root.name}"]), file=sys.stderr)
        return 1
    print("ok: " + "; ".join(f"{k} {v}" for k, v in rows))
    return 0


#: The lines the exported copy ends with, so that ``python check_labels.py`` exits with
#: :func:`main`'s status (appended by the export: the package itself never exits).
SCRIPT_FOOTER = '\n\nif __name__ == "__main__":\n    sys.exit(main())\n'
