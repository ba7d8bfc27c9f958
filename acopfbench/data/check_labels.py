"""Check an exported acopfbench dataset's label semantics from its files alone.

Shipped in every exported folder (``python check_labels.py`` there, or ``python check_labels.py
FOLDER``); needs only pandas (with a Parquet engine, pyarrow).  It checks:

1. ``SHA256SUMS`` lists every file but itself, and every file has its listed SHA-256;
2. at most one global label per sample, and the samples table agrees with it (``global_branch``,
   ``f_global``);
3. every local label is proved suboptimal: its objective is above its sample's global objective
   and ``suboptimality_at_least = (objective - f_global) / objective`` is > 0 and equals that ratio;
4. ``certified`` is exactly ``gap <= CERTIFIED_GAP``;
5. the summary table of ``README.md`` equals the one recomputed from the rows.

Prints ``ok`` and the summary, exit status 0; otherwise one line per problem (naming the file,
the row within it, the sample and the branch) and exit status 1.  (The package's module holds
the checks; the exported copy adds the two lines :data:`SCRIPT_FOOTER` that run :func:`main`.)
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import pandas as pd

#: ``certified`` holds when ``gap = (f_global - lower_bound) / f_global <= CERTIFIED_GAP``.
CERTIFIED_GAP = 1e-4

SUMMARY_BEGIN = "<!-- summary: recomputed from the rows by check_labels.py -->"
SUMMARY_END = "<!-- end of summary -->"
SPLITS = ("train", "validation", "test", "no_global")
RTOL = 1e-9


def read_table(root: Path, table: str) -> pd.DataFrame:
    """Every Parquet file of ``table``, concatenated in file-name order, with ``at_file`` (the path in
    the folder) and ``at_row`` (the row within that file)."""
    parts = []
    for path in sorted((root / table).glob("*.parquet")):
        df = pd.read_parquet(path)
        df["at_file"] = f"{table}/{path.name}"
        df["at_row"] = range(len(df))
        parts.append(df)
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


def _fmt_share(x: float) -> str:
    return "nan" if pd.isna(x) else f"{x:.4f}"


def _fmt_gap(x: float) -> str:
    return "nan" if pd.isna(x) else f"{x:.3e}"


def summary(samples: pd.DataFrame, solutions: pd.DataFrame, branches: pd.DataFrame) -> list[tuple[str, str]]:
    """The card's summary, recomputed from the rows: (quantity, value as the card prints it)."""
    n = len(samples)
    ok_per_sample = solutions[solutions.status == "ok"].groupby("sample").size()
    multi = ok_per_sample.reindex(samples["sample"], fill_value=0) >= 2
    rows = [("samples", str(n)), ("solutions (rows)", str(len(solutions))),
            ("optima at nominal load", str(len(branches))),
            ("share of loads with two or more optima", _fmt_share(multi.mean() if n else float("nan"))),
            ("samples with a global label", str(int((samples.global_branch >= 0).sum())))]
    for s in SPLITS:
        rows.append((f"samples in {s}", str(int((samples.split == s).sum()))))
    if "certified" in samples:
        gap = samples.gap.dropna()
        rows += [("certified share", _fmt_share(samples.certified.mean() if n else float("nan"))),
                 ("gap median", _fmt_gap(gap.median() if len(gap) else float("nan"))),
                 ("gap max", _fmt_gap(gap.max() if len(gap) else float("nan")))]
    return rows


def summary_markdown(rows: list[tuple[str, str]]) -> str:
    """The summary as the card's Markdown table, between its two marker comments."""
    lines = [SUMMARY_BEGIN, "", "| quantity | value |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in rows]
    return "\n".join(lines + ["", SUMMARY_END])


def card_summary(readme: str) -> list[tuple[str, str]]:
    """The summary table the card states (the rows between the markers)."""
    if SUMMARY_BEGIN not in readme or SUMMARY_END not in readme:
        return []
    block = readme.split(SUMMARY_BEGIN, 1)[1].split(SUMMARY_END, 1)[0]
    cells = [[c.strip() for c in ln.strip().strip("|").split("|")] for ln in block.splitlines() if ln.startswith("|")]
    return [(c[0], c[1]) for c in cells[2:] if len(c) == 2]


def check_checksums(root: Path) -> list[str]:
    listed = {}
    for ln in (root / "SHA256SUMS").read_text().splitlines():
        digest, name = ln.split(maxsplit=1)
        listed[name.lstrip("*")] = digest
    files = {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()} - {"SHA256SUMS"}
    out = [f"{name}: not listed in SHA256SUMS" for name in sorted(files - set(listed))]
    for name, digest in sorted(listed.items()):
        path = root / name
        if not path.is_file():
            out.append(f"{name}: listed in SHA256SUMS but absent")
        elif hashlib.sha256(path.read_bytes()).hexdigest() != digest:
            out.append(f"{name}: SHA-256 differs from SHA256SUMS")
    return out


def _where(r) -> str:
    return f"{r.at_file} row {r.at_row} (sample {r.sample}, branch {r.branch})"


def check_labels(samples: pd.DataFrame, solutions: pd.DataFrame) -> list[str]:
    """Checks 2 to 4 of the module docstring."""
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
    return out


def check(root: Path) -> tuple[list[str], list[tuple[str, str]]]:
    """(problems, recomputed summary) of the exported folder ``root``."""
    problems = check_checksums(root)
    samples, solutions, branches = (read_table(root, t) for t in ("samples", "solutions", "branches"))
    problems += check_labels(samples, solutions)
    rows = summary(samples, solutions, branches)
    stated = card_summary((root / "README.md").read_text(encoding="utf-8"))
    if stated != rows:
        diff = [f"{k}: card {dict(stated).get(k, 'absent')}, rows {v}" for k, v in rows if dict(stated).get(k) != v]
        problems.append("README.md summary differs from the rows: " + ("; ".join(diff) or "other quantities"))
    return problems, rows


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    root = Path(args[0]) if args else Path(__file__).resolve().parent
    problems, rows = check(root)
    for p in problems:
        print(p, file=sys.stderr)
    if problems:
        print(f"check_labels: {len(problems)} problem(s) in {root.name}", file=sys.stderr)
        return 1
    print("ok: " + "; ".join(f"{k} {v}" for k, v in rows))
    return 0


#: The lines the exported copy ends with, so that ``python check_labels.py`` exits with
#: :func:`main`'s status (appended by the export: the package itself never exits).
SCRIPT_FOOTER = '\n\nif __name__ == "__main__":\n    sys.exit(main())\n'
