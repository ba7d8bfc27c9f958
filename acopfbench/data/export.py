"""Export a labelled dataset as one self-contained, deterministic folder that needs no acopfbench:

    <dir>/README.md            data card (Hugging Face YAML front matter + schema, provenance, ...)
    <dir>/croissant.json       MLCommons Croissant 1.0
    <dir>/dataset.json         the card's provenance and counts as JSON
    <dir>/SHA256SUMS           every other file's SHA-256 (``sha256sum -c SHA256SUMS``)
    <dir>/<case>.m             the network exactly as solved (its modifications applied, listed in its header)
    <dir>/check_labels.py      the label checks, pandas only (:mod:`acopfbench.data.check_labels`)
    <dir>/load_graphs.py       HeteroData per solution, without acopfbench (:mod:`acopfbench.data.load_graphs`)
    <dir>/graph/<type>.parquet the shared topology of the graph view (:mod:`acopfbench.data.graph`)
    <dir>/samples/<split>-0000k-of-0000N.parquet     one row per sampled load
    <dir>/solutions/<split>-0000k-of-0000N.parquet   one row per load and branch, Lagrangian targets joined
    <dir>/branches/nominal-00000-of-00001.parquet    the nominal optima

Splits ``train``, ``validation``, ``test``, ``no_global`` (:mod:`acopfbench.data.export_tables`);
schema :mod:`acopfbench.data.columns`.  The same cache gives the same bytes: no timestamp of the
export is written (the creation date is the labels' build), no path of the machine, rows and keys
in a fixed order.  The folder is written beside ``dir`` and moved into place.  An existing ``dir``
is replaced only when it is empty or provably an earlier export: its ``dataset.json`` of format
``acopfbench-export`` and every file in it listed in its ``SHA256SUMS`` with those bytes (nothing a
user added or changed there); anything else is refused with :class:`ConfigError` naming the files
that would be lost, and only the earlier export's own files are removed.

``dataset.json`` records each data file (Parquet, the network, the two scripts) with its SHA-256,
size and rows (``data_files``), ``croissant.json`` the Parquet files' SHA-256, ``SHA256SUMS`` every
file; :meth:`acopfbench.data.folder.ExportedFolder.verify` and ``check_labels.py`` hold the three
together.  The SHA-256 of ``SHA256SUMS`` itself (:func:`export_dataset`'s ``sha256sums_sha256``) is
the digest to pin (``data.source_sha256``) when the folder is passed on.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from acopfbench.core.errors import ConfigError
from acopfbench.core.tolerances import CERTIFIED_GAP
from acopfbench.data import check_labels as checks
from acopfbench.data import load_graphs
from acopfbench.data.card import citation, intro, write_card
from acopfbench.data.columns import FORMAT_VERSION, TABLES, dimensions, table_columns
from acopfbench.data.croissant import croissant
from acopfbench.data.graph import graph_columns, graph_frames
from acopfbench.data.export_tables import (assign_splits, branches_frame, parquet_bytes, samples_frame, solutions_frame,
                                           split_files, status_flags, to_arrow)

#: Data licences the card may name: Hugging Face id -> (name, URL).
LICENSES = {
    "mit": ("MIT License", "https://spdx.org/licenses/MIT.html"),
    "cc-by-4.0": ("Creative Commons Attribution 4.0 International", "https://creativecommons.org/licenses/by/4.0/"),
    "cc-by-sa-4.0": ("Creative Commons Attribution-ShareAlike 4.0 International",
                     "https://creativecommons.org/licenses/by-sa/4.0/"),
    "cc0-1.0": ("Creative Commons Zero 1.0 Universal", "https://creativecommons.org/publicdomain/zero/1.0/"),
    "odc-by": ("Open Data Commons Attribution License 1.0", "https://opendatacommons.org/licenses/by/1-0/"),
}

#: What acopfbench knows of the bundled networks' terms (the card repeats it; check the source).
NETWORK_TERMS = {
    "case22loop": "the file states no licence; it is the authors' public research data, redistributed as in its "
                  "public source repository: cite Bukhsh et al. (2013)",
    "case118mod": "the file states no licence; it is the authors' public research data, redistributed as in its "
                  "public source repository: cite Bukhsh et al. (2013)",
    "case39": "MATPOWER's case files are distributed with MATPOWER under its 3-clause BSD licence: keep its notice "
              "and cite MATPOWER (Zimmerman, Murillo-Sanchez, Thomas, 2011)",
}
OTHER_TERMS = "not known to acopfbench: those of the file's source"


@dataclass(frozen=True)
class ExportSettings:
    """The split (``seed``, ``test_frac``, ``val_frac``: a run's ``seed``, ``data.test_frac`` and
    ``model.val_frac``), the data licence (a key of :data:`LICENSES`), the dataset version and the
    most rows per Parquet file."""

    seed: int = 0
    test_frac: float = 0.1
    val_frac: float = 0.1
    license: str = "mit"
    version: str = "1.0.0"
    rows_per_file: int = 50_000

    def __post_init__(self):
        if self.license not in LICENSES:
            raise ConfigError(f"export.license={self.license!r}: expected one of {', '.join(LICENSES)}")
        if int(self.rows_per_file) < 1:
            raise ConfigError(f"export.rows_per_file={self.rows_per_file!r}: must be an integer >= 1")


def network_dims(net) -> dict[str, int]:
    tables = net.case.tables if net.case is not None else {}
    n_br = len(tables["branch"]) if "branch" in tables else net.n_branch
    n_gen = len(tables["gen"]) if "gen" in tables else net.n_gen
    return dimensions(net.n_bus, net.n_gen, net.n_branch, int(net.has_flow_limits.sum()),
                      int(net.has_angle_limits.sum()), n_br, n_gen)


def network_layout(net) -> dict:
    """The index maps the card states: external bus numbers, the file rows of generators and
    branches, and which branches have flow-limit and angle-difference rows in ``lam_g``."""
    ints = lambda a: [int(v) for v in np.asarray(a).ravel()]  # noqa: E731
    return {"bus_ids": ints(net.bus_ids), "gen_rows": ints(net.gen_rows), "gen_bus_ids": ints(net.bus_ids[net.gen_bus]),
            "branch_rows": ints(net.branch_rows), "flow_limited": ints(np.flatnonzero(net.has_flow_limits)),
            "angle_limited": ints(np.flatnonzero(net.has_angle_limits))}


def network_file(net) -> tuple[str, bytes, dict]:
    """(file name, bytes, record) of the network as solved: the parsed case (its modification
    statements applied) written as MATPOWER, its source and modifications in the header."""
    from acopfbench.grid.cases import BUNDLED
    from acopfbench.grid.matpower import write_case
    name = f"{net.name}.m"
    base = net.modified_from or net.name
    source, modification = BUNDLED.get(base, (None, f"the MATPOWER file {Path(net.source).name}", "none"))[1:]
    statements = list(net.case.modifications)
    header = (f"{net.name}: the network of this dataset, exactly as acopfbench solved it.\nSource: {source}.\n"
              f"Modification: {modification}.\nStatements of the source file applied: "
              f"{'; '.join(statements) or 'none'}.\nWritten by acopfbench's export from the parsed tables.")
    with tempfile.TemporaryDirectory() as tmp:
        write_case(net.case, Path(tmp) / name, header)
        data = (Path(tmp) / name).read_bytes()
    rec = {"file": name, "sha256": hashlib.sha256(data).hexdigest(), "fingerprint": net.fingerprint(),
           "base_mva": float(net.base_mva), "source": source, "modification": modification,
           "statements_applied": statements, "terms": NETWORK_TERMS.get(base, OTHER_TERMS)}
    return name, data, rec


def _jsonable(obj):
    return json.loads(json.dumps(obj, default=lambda o: o.item() if hasattr(o, "item") else str(o)))


def export_tables(ds, net, dims, splits) -> dict:
    """The three tables as Arrow tables (schema of :func:`acopfbench.data.columns.table_columns`)."""
    variants = tuple(ds.meta.get("variants", {}))
    cert = ds.samples["cert_relaxation"].iloc[0] if "cert_relaxation" in ds.samples and len(ds.samples) else ""
    cols = {t: table_columns(t, variants, cert) for t in TABLES}
    from acopfbench.data.store import DatasetStore
    discovery = DatasetStore(Path(ds.path)).read_json("branches.json") if ds.path else {}
    frames = {"samples": samples_frame(ds, splits, status_flags(dims["n_branch_file"], net.branch_rows),
                                       status_flags(dims["n_gen_file"], net.gen_rows), net.branch_rows, net.gen_rows),
              "solutions": solutions_frame(ds, splits),
              "branches": branches_frame(ds, dims["n_bus"], dims["n_gen"], discovery)}
    meta = {"format_version": FORMAT_VERSION, "key": ds.meta.get("key"), "case": net.name}
    return {t: to_arrow(frames[t], cols[t], dims, t, {**meta, "table": t}) for t in TABLES}, cols, discovery


def graph_files(net) -> tuple[dict[str, bytes], dict]:
    """The graph view's files (``graph/<type>.parquet``, one row per node or edge, the schema of
    :func:`~acopfbench.data.graph.graph_columns`) and their record in ``dataset.json``."""
    frames = graph_frames(net)
    meta = {"format_version": FORMAT_VERSION, "case": net.name}
    tables = {t: to_arrow(df, graph_columns(t), {}, f"graph/{t}", {**meta, "table": t}) for t, df in frames.items()}
    files = {f"graph/{t}.parquet": parquet_bytes(tab) for t, tab in tables.items()}
    rec = {"reader": "load_graphs.py", "files": {t: f"graph/{t}.parquet" for t in frames},
           "rows": {t: int(len(df)) for t, df in frames.items()},
           "arrow_bytes": {t: int(tab.nbytes) for t, tab in tables.items()},
           "node_features": load_graphs.NODE_FEATURES, "node_targets": load_graphs.NODE_TARGETS,
           "edge_features": load_graphs.EDGE_FEATURES, "edge_targets": load_graphs.EDGE_TARGETS,
           "links": load_graphs.LINKS, "split_aliases": load_graphs.SPLIT_ALIASES}
    br = pd.concat([frames["ac_line"], frames["transformer"]])
    rec["conventions"] = {"phase_shifters_without_tap": int((~frames["transformer"]["has_tap"]).sum()),
                          "unlimited_rate_a": int((~br["flow_limited"]).sum()),
                          "angle_limited": int(br["angle_limited"].sum()),
                          "clamped_by_powermodels": int(((br["angmin_pm"] != br["angmin"]) |
                                                         (br["angmax_pm"] != br["angmax"])).sum())}
    return files, rec


def _record(ds, net, settings: ExportSettings, software: dict, dims, net_rec, discovery, tables) -> dict:
    """The export's ``dataset.json``: provenance, splits, dimensions, layout and counts."""
    meta = ds.meta
    counts, arrow_bytes = {}, {}
    for t, tab in tables.items():
        split = np.asarray(tab.column("split").to_pylist(), dtype=object)
        names = list(dict.fromkeys(split.tolist()))
        counts[t] = {s: int((split == s).sum()) for s in names}
        arrow_bytes[t] = {s: int(tab.filter(tab.column("split").to_numpy(zero_copy_only=False) == s).nbytes)
                          for s in names}
    counts["samples_total"] = int(len(ds.samples))
    lic = LICENSES[settings.license]
    return _jsonable({
        "format": "acopfbench-export", "format_version": FORMAT_VERSION, "dataset_version": settings.version,
        "name": f"acopfbench-{net.name}-{meta['key']}", "case": net.name, "key": meta["key"],
        "pretty_name": f"acopfbench {net.name}: every local ACOPF optimum, certified global labels "
                       f"({len(ds.samples)} loads)",
        "content": meta["content"], "created": meta.get("created", "unknown"),
        "variants": meta.get("variants", {}), "n_samples": int(len(ds.samples)),
        "splits": {"seed": settings.seed, "test_frac": settings.test_frac, "val_frac": settings.val_frac,
                   "n_labelled": int((ds.samples.global_branch >= 0).sum())},
        "dims": dims, "layout": network_layout(net), "network": net_rec,
        "license": {"id": settings.license, "name": lic[0], "url": lic[1]},
        "software": {"build": meta.get("software"), "export": software},
        "discovery": discovery, "certified_gap": CERTIFIED_GAP,
        "counts": counts, "arrow_bytes": arrow_bytes, "summary": ds.summary(),
    })


def _meta(data: bytes, rows: int | None = None) -> dict:
    out = {"sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}
    return out if rows is None else {**out, "rows": rows}


def build_files(ds, net, settings: ExportSettings, software: dict) -> tuple[dict[str, bytes], dict]:
    """Every file of the export, path -> bytes, and its ``dataset.json`` record."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    dims = network_dims(net)
    splits = assign_splits(ds.samples, settings.seed, settings.test_frac, settings.val_frac, net.name)
    tables, cols, discovery = export_tables(ds, net, dims, splits)
    files: dict[str, bytes] = {}
    rows: dict[str, int] = {}
    for t, tab in tables.items():
        for path, data in split_files(tab, t, int(settings.rows_per_file)).items():
            files[path] = data
            rows[path] = pq.read_metadata(pa.BufferReader(data)).num_rows
    net_name, net_bytes, net_rec = network_file(net)
    files[net_name] = net_bytes
    files["check_labels.py"] = (Path(checks.__file__).read_text(encoding="utf-8") + checks.SCRIPT_FOOTER).encode()
    files["load_graphs.py"] = (Path(load_graphs.__file__).read_text(encoding="utf-8") + checks.SCRIPT_FOOTER).encode()
    graph, graph_rec = graph_files(net)
    files.update(graph)
    rows.update({p: graph_rec["rows"][t] for t, p in graph_rec["files"].items()})
    if ds.meta.get("load_profile_csv"):  # the profile sampler's series: the loads can be drawn again from it
        files["load_profile.csv"] = str(ds.meta["load_profile_csv"]).encode()
    info = _record(ds, net, settings, software, dims, net_rec, discovery, tables)
    info["graph"] = _jsonable(graph_rec)
    info["files_per_split"] = {t: {p.split("/")[1].split("-")[0]: int(p.rsplit("-of-", 1)[1][:5])
                                   for p in files if p.startswith(f"{t}/")} for t in TABLES}
    # every file so far (dataset.json cannot hold its own digest; croissant.json and the card hold it)
    info["data_files"] = {p: _meta(b, rows.get(p)) for p, b in sorted(files.items())}
    files["dataset.json"] = json.dumps(info, indent=1, sort_keys=True).encode()
    meta = {p: _meta(b, rows.get(p)) for p, b in files.items()}
    frames = {t: tables[t].to_pandas() for t in TABLES}
    summary = checks.summary(frames["samples"], frames["solutions"], frames["branches"])
    features = {t: [c.feature(dims) for c in cols[t]] for t in TABLES}
    files["README.md"] = write_card(info, cols, features, meta, summary).encode()
    graph_cols = {t: graph_columns(t) for t in graph_rec["files"]}
    doc = croissant(info, cols, meta, citation(info), intro(info).split("\n\n")[1].replace("\n", " "), graph_cols)
    files["croissant.json"] = (json.dumps(doc, indent=1) + "\n").encode()
    files["SHA256SUMS"] = "".join(f"{hashlib.sha256(b).hexdigest()}  {p}\n" for p, b in sorted(files.items())).encode()
    return files, info


#: How many of the files a refused ``export.dir`` would lose its message names.
NAMED = 3


def _entries(folder: Path) -> tuple[list[str], list[str]]:
    """(every entry that is not a folder, every folder) under ``folder``, as relative paths; a
    symbolic link is an entry (never followed)."""
    entries, dirs = [], []
    for top, subdirs, names in os.walk(folder):
        rel = Path(top).relative_to(folder)
        for d in subdirs:
            (entries if (Path(top) / d).is_symlink() else dirs).append((rel / d).as_posix())
        entries += [(rel / n).as_posix() for n in names]
    return sorted(entries), sorted(dirs)


def _earlier_export(out: Path) -> tuple[list[str], list[str]]:
    """(files of the folder ``out`` that replacing it would remove, those it would lose): it is an
    earlier export when its ``dataset.json`` has format ``acopfbench-export`` and every file is
    ``SHA256SUMS``, Python's bytecode of its scripts (``__pycache__/load_graphs.*.pyc``, written where
    one imported them) or listed there with the same SHA-256; every other entry would be lost (all of
    them when the folder is no export)."""
    entries, _ = _entries(out)
    try:
        if (out / "dataset.json").is_symlink():
            raise ValueError("a link")
        info = json.loads((out / "dataset.json").read_text(encoding="utf-8"))
        listed = checks.read_sums(out)
        is_export = isinstance(info, dict) and info.get("format") == "acopfbench-export"
    except (OSError, ValueError, checks.CheckStop):
        is_export = False
    if not is_export:
        return entries, entries
    lost = []
    for rel in entries:
        path = out / rel
        if (rel == "SHA256SUMS" or checks.BYTECODE.match(rel)) and path.is_file() and not path.is_symlink():
            continue  # the export's own: its checksums, and the bytecode of its scripts where one imported them
        if path.is_symlink() or not path.is_file() or rel not in listed:
            lost.append(rel)
        elif checks.sha256_file(path) != listed[rel]:
            lost.append(f"{rel} (changed since the export)")
    return entries, lost


def check_export_dir(out: Path) -> list[str]:
    """Refuse (:class:`ConfigError`, one line) an ``export.dir`` that cannot be written or whose
    replacement would lose a file; returns the files of the earlier export there (none when ``out``
    is absent or empty)."""
    if out.is_symlink():
        raise ConfigError(f"export.dir={out}: is a symbolic link; give the folder itself")
    if out.exists() and not out.is_dir():
        raise ConfigError(f"export.dir={out}: exists and is not a folder")
    above = out.parent
    while not above.exists() and above != above.parent:
        above = above.parent
    if not above.is_dir():
        raise ConfigError(f"export.dir={out}: {above} is a file, not a folder")
    if not out.exists():
        return []
    entries, lost = _earlier_export(out)
    if lost:
        more = f", and {len(lost) - NAMED} more" if len(lost) > NAMED else ""
        raise ConfigError(f"export.dir={out}: holds files that are not part of an earlier export "
                          f"({', '.join(lost[:NAMED])}{more}): they would be lost; choose a new or empty folder "
                          f"or move them")
    locked = [d for d in [out, *(out / d for d in _entries(out)[1])] if not os.access(d, os.W_OK)]
    if entries and locked:
        raise ConfigError(f"export.dir={out}: the earlier export there is read-only ({locked[0]}), so it cannot "
                          f"be replaced; make it writable or choose another folder")
    return entries


def _replace_dir(tmp: Path, out: Path, earlier: list[str]) -> None:
    """Move the written folder ``tmp`` to ``out``; an earlier export there (its files ``earlier``,
    checked by :func:`check_export_dir`) is moved aside and only those files and the folders they
    leave empty are removed.  A file that appeared in it meanwhile keeps the old folder (warned)."""
    if not out.exists():
        os.replace(tmp, out)
        return
    old = out.with_name(f".{out.name}.old-{os.getpid()}")
    os.replace(out, old)
    os.replace(tmp, out)
    for rel in earlier:
        (old / rel).unlink(missing_ok=True)
    for d in sorted(_entries(old)[1], key=lambda d: -d.count("/")):
        try:
            (old / d).rmdir()
        except OSError:
            pass
    try:
        old.rmdir()
    except OSError:
        warnings.warn(f"export.dir={out}: files appeared in the earlier export while this one was written; "
                      f"they are kept in {old}", stacklevel=3)


def export_dataset(ds, net, out_dir: str | Path, settings: ExportSettings | None = None,
                   software: dict | None = None) -> dict:
    """Write the export of the labelled dataset ``ds`` of network ``net`` to ``out_dir`` (see the
    module docstring); ``software``: the exporting environment (versions, commit) for the card.
    Returns the ``dataset.json`` record with ``files`` (path -> sha256, bytes, rows) and
    ``sha256sums_sha256`` (the SHA-256 of ``SHA256SUMS``, the digest to pin) added.  An ``out_dir``
    that cannot be written, or whose replacement would lose a file, raises :class:`ConfigError`
    before anything is written."""
    settings = settings or ExportSettings()
    out = Path(out_dir)
    check_export_dir(out)
    files, info = build_files(ds, net, settings, dict(software or {}))
    tmp = None
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
        for path, data in files.items():
            (tmp / path).parent.mkdir(parents=True, exist_ok=True)
            (tmp / path).write_bytes(data)
        os.chmod(tmp, 0o755)
        _replace_dir(tmp, out, check_export_dir(out))  # checked again: the folder may have changed meanwhile
    except OSError as exc:
        where = exc.filename or out
        raise ConfigError(f"export.dir={out}: cannot write the export ({exc.strerror or exc} at {where})") from None
    finally:
        if tmp is not None and tmp.exists():
            shutil.rmtree(tmp)
    return {**info, "files": {p: _meta(b) for p, b in sorted(files.items())},
            "sha256sums_sha256": hashlib.sha256(files["SHA256SUMS"]).hexdigest()}
