"""The tables of an exported dataset: the fixed splits, the three frames in the schema's column
order (:mod:`acopfbench.data.columns`), their Arrow tables with fixed-length arrays, and the Parquet
files per table and split (named as Hugging Face ``datasets`` detects splits:
``<table>/<split>-00000-of-0000N.parquet``).

**Splits** (:func:`assign_splits`): the samples with a global label are split exactly as
:func:`acopfbench.data.trainset.training_set` splits them for the same ``seed`` and ``test_frac``
(:func:`~acopfbench.data.trainset.draw_split`, one definition); the training samples are then
split into ``train`` and ``validation`` by
:func:`~acopfbench.data.trainset.validation_split` (the rows the MLPs hold out for early stopping
when trained on the training set in its row order); the samples without a global label form
``no_global``.  Every sample and every solve (failed and merged ones too) is in exactly one split.
"""

from __future__ import annotations

import io

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from acopfbench.core.errors import DatasetError
from acopfbench.data.columns import BRANCH_SPLIT, SPLITS, Column, arrow_schema
from acopfbench.data.trainset import draw_split, validation_split

#: Rows per Parquet row group (small groups let a reader fetch part of a file).
ROW_GROUP = 2000


def assign_splits(samples: pd.DataFrame, seed: int, test_frac: float, val_frac: float,
                  case: str = "?") -> pd.DataFrame:
    """``sample``, ``split``, ``draw`` of every sample, in file order: train, validation and test in
    draw order (the training set's and the test set's row order), then no_global by sample."""
    test_ids, train_ids, _, _ = draw_split(samples, seed, test_frac, case)
    val_pos, _ = validation_split(len(train_ids), val_frac, seed)
    is_val = np.zeros(len(train_ids), bool)
    is_val[val_pos] = True
    n_test = len(test_ids)
    drawn = pd.DataFrame({"sample": np.r_[test_ids, train_ids].astype(np.int64),
                          "draw": np.arange(n_test + len(train_ids), dtype=np.int64),
                          "split": ["test"] * n_test + ["validation" if v else "train" for v in is_val]})
    rest = np.sort(samples.loc[samples.global_branch < 0, "sample"].to_numpy()).astype(np.int64)
    none = pd.DataFrame({"sample": rest, "draw": np.full(len(rest), -1, np.int64), "split": "no_global"})
    out = pd.concat([drawn, none], ignore_index=True)
    out["_order"] = out["split"].map({s: i for i, s in enumerate(SPLITS)})
    return out.sort_values(["_order", "draw", "sample"], kind="stable").drop(columns="_order").reset_index(drop=True)


def status_flags(n_file: int, rows) -> np.ndarray:
    """int8 flags over the ``n_file`` rows of a network file's table: 1 for the rows in service."""
    out = np.zeros(n_file, np.int8)
    out[np.asarray(rows, int)] = 1
    return out


def sample_statuses(smp: pd.DataFrame, column: str, flags: np.ndarray, rows) -> list[np.ndarray]:
    """Each sample's element statuses: ``flags`` (:func:`status_flags`), with the file row of the
    element its ``column`` names (``br_out``/``gen_out``: an internal index, -1 for none; present where
    the samples' topology varies) set to 0."""
    if column not in smp:
        return [flags] * len(smp)
    out = []
    for k in smp[column].to_numpy(np.int64):
        f = flags.copy()
        if k >= 0:
            f[np.asarray(rows, int)[k]] = 0
        out.append(f)
    return out


def samples_frame(ds, splits: pd.DataFrame, br_status: np.ndarray, gen_status: np.ndarray, branch_rows=(),
                  gen_rows=()) -> pd.DataFrame:
    """The samples table: the dataset's samples with their split, draw and element statuses (the
    in-service rows ``br_status``, ``gen_status``, less each sample's element out: the file rows
    ``branch_rows``/``gen_rows`` of its ``br_out``/``gen_out``), rows in the order of ``splits``."""
    smp = splits.merge(ds.samples, on="sample", how="left", validate="one_to_one")
    if "status" not in smp:  # labelled by continuation alone: ok exactly where a global label is
        smp["status"] = np.where(smp["global_branch"] >= 0, "ok", "failed")
    if "n_optima" not in smp:
        smp["n_optima"] = smp["n_ok"].astype(np.int64)
    smp["br_status"] = sample_statuses(smp, "br_out", br_status, branch_rows)
    smp["gen_status"] = sample_statuses(smp, "gen_out", gen_status, gen_rows)
    # the outage travels as the file rows' statuses; the build's internal indices stay in the cache
    return smp.drop(columns=[c for c in ("br_out", "gen_out") if c in smp])


def solutions_frame(ds, splits: pd.DataFrame) -> pd.DataFrame:
    """The solutions table (Lagrangian targets already joined by the build): every solve of every
    sample with its sample's split, rows by the samples' order, then by branch."""
    pos = pd.Series(np.arange(len(splits)), index=splits["sample"].to_numpy())
    sol = ds.solutions.copy()
    sol["split"] = splits.set_index("sample").loc[sol["sample"], "split"].to_numpy()
    sol["_pos"] = pos.loc[sol["sample"]].to_numpy()
    return sol.sort_values(["_pos", "branch"], kind="stable").drop(columns="_pos").reset_index(drop=True)


def branches_frame(ds, n_bus: int, n_gen: int, discovery: dict) -> pd.DataFrame:
    """The nominal optima: objective, discovery's record, the point unpacked from ``x`` (``[va, vm,
    pg, qg]``) and its multipliers."""
    hits = [o.get("hits", -1) for o in discovery.get("optima", [])]
    rows = []
    for b in ds.branches:
        x = np.asarray(b.x, float)
        lam_g = np.asarray(b.lam_g, float)
        rows.append({"branch": int(b.index), "split": BRANCH_SPLIT, "objective": float(b.objective),
                     "found_by": str(b.found_by), "hits": int(hits[b.index]) if b.index < len(hits) else -1,
                     "va": x[:n_bus], "vm": x[n_bus:2 * n_bus], "pg": x[2 * n_bus:2 * n_bus + n_gen],
                     "qg": x[2 * n_bus + n_gen:], "lam_p": lam_g[:n_bus], "lam_q": lam_g[n_bus:2 * n_bus],
                     "x": x, "lam_g": lam_g, "lam_x": np.asarray(b.lam_x, float)})
    return pd.DataFrame(rows)


def _fixed(values, n: int, dtype, where: str) -> np.ndarray:
    """The cells of one array column as an (rows, n) array: a cell of length n as it is, a missing
    or NaN-only cell (a solve that returned no state) as NaN."""
    out = np.full((len(values), n), np.nan if dtype == np.float64 else 0, dtype=dtype)
    for i, v in enumerate(values):
        a = np.asarray(v if v is not None else [np.nan], dtype=float).ravel()
        if a.size == n:
            out[i] = a
        elif not np.all(np.isnan(a)):
            raise DatasetError(f"{where}: row {i} has {a.size} entries, the schema {n}")
    return out


def to_arrow(df: pd.DataFrame, columns: tuple[Column, ...], dims: dict[str, int], table: str,
             table_meta: dict) -> pa.Table:
    """The Arrow table of ``df`` in the schema of ``columns``; a frame column the schema does not
    document, or a documented one the frame lacks, is a :class:`DatasetError`."""
    names = [c.name for c in columns]
    extra, missing = sorted(set(df.columns) - set(names)), [n for n in names if n not in df.columns]
    if extra or missing:
        raise DatasetError(f"{table}: the dataset's columns differ from the export schema (acopfbench/data/columns.py): "
                           f"undocumented {extra or 'none'}, missing {missing or 'none'}")
    arrays = []
    for c in columns:
        if c.length:
            n = int(dims[c.length])
            dt = np.int8 if c.dtype == "int8" else np.float64
            flat = _fixed(df[c.name].tolist(), n, dt, f"{table}.{c.name}").ravel()
            arrays.append(pa.FixedSizeListArray.from_arrays(pa.array(flat, type=c.arrow_type(dims).value_type), n))
        elif c.dtype == "string":
            arrays.append(pa.array([str(v) for v in df[c.name]], type=pa.string()))
        else:
            arrays.append(pa.array(df[c.name].to_numpy(), type=c.arrow_type(dims)))
    return pa.Table.from_arrays(arrays, schema=arrow_schema(columns, dims, table_meta))


def parquet_bytes(table: pa.Table) -> bytes:
    """One Parquet file's bytes: zstd, page checksums, statistics; the same bytes for the same
    table and pyarrow version (no timestamps are written)."""
    buf = io.BytesIO()
    pq.write_table(table, buf, compression="zstd", write_page_checksum=True, row_group_size=ROW_GROUP)
    return buf.getvalue()


def split_files(table: pa.Table, name: str, rows_per_file: int) -> dict[str, bytes]:
    """``{"<name>/<split>-0000k-of-0000N.parquet": bytes}`` of every non-empty split of ``table``
    (its ``split`` column), at most ``rows_per_file`` rows per file."""
    split = np.asarray(table.column("split").to_pylist(), dtype=object)
    out = {}
    for s in dict.fromkeys(split.tolist()):
        idx = np.flatnonzero(split == s)
        n_files = max(1, -(-len(idx) // rows_per_file))
        for k in range(n_files):
            part = table.take(pa.array(idx[k * rows_per_file:(k + 1) * rows_per_file]))
            out[f"{name}/{s}-{k:05d}-of-{n_files:05d}.parquet"] = parquet_bytes(part)
    return out
