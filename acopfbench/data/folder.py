"""Reading an exported dataset folder (:mod:`acopfbench.data.export`) with pyarrow and pandas only:
its record (``dataset.json``), its checksums, and its tables per split.  Imports neither casadi
nor the solver stack, so the training views (:mod:`acopfbench.learning.folder_dataset`) and the
import back (:mod:`acopfbench.data.imported`) share it."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from acopfbench.core.errors import DatasetError


class ExportedFolder:
    """One exported dataset folder: ``info`` (its ``dataset.json``) and its Parquet tables."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        path = self.root / "dataset.json"
        try:
            self.info = json.loads(path.read_text())
        except FileNotFoundError:
            raise DatasetError(f"{self.root}: no dataset.json, so not an exported acopfbench dataset "
                               f"(`acopfbench-export case=... export.dir=...` writes one)") from None
        except ValueError as exc:
            raise DatasetError(f"{path}: not valid JSON ({exc})") from None
        if self.info.get("format") != "acopfbench-export":
            raise DatasetError(f"{path}: format {self.info.get('format')!r}, expected 'acopfbench-export'")
        self._frames: dict = {}

    @property
    def dims(self) -> dict[str, int]:
        return self.info["dims"]

    def files(self, table: str, splits=None) -> list[Path]:
        """The Parquet files of ``table`` (those of ``splits`` only, in the given order; all by name
        when None)."""
        folder = self.root / table
        if splits is None:
            return sorted(folder.glob("*.parquet"))
        if isinstance(splits, str):
            splits = (splits,)
        return [p for s in splits for p in sorted(folder.glob(f"{s}-*.parquet"))]

    def arrow(self, table: str, splits=None) -> pa.Table:
        """``table`` (of ``splits``) as one Arrow table, the files in order, rows as written."""
        files = self.files(table, splits)
        if not files:
            raise DatasetError(f"{self.root}: no {table} files for split(s) {splits}")
        return pa.concat_tables([pq.read_table(p) for p in files])

    def frame(self, table: str, splits=None) -> pd.DataFrame:
        """``table`` (of ``splits``) as pandas, array cells as float64 numpy arrays (read once per
        folder object; a copy each call)."""
        key = (table, splits if splits is None or isinstance(splits, str) else tuple(splits))
        if key not in self._frames:
            self._frames[key] = self.arrow(table, splits).to_pandas()
        return self._frames[key].copy()

    def verify(self) -> None:
        """:class:`DatasetError` naming the first file whose SHA-256 differs from ``SHA256SUMS`` (or
        that is missing, or unlisted)."""
        try:
            lines = (self.root / "SHA256SUMS").read_text().splitlines()
        except FileNotFoundError:
            raise DatasetError(f"{self.root}: no SHA256SUMS, the files cannot be verified") from None
        listed = dict(reversed(ln.split(maxsplit=1)) for ln in lines if ln.strip())
        present = {p.relative_to(self.root).as_posix() for p in self.root.rglob("*") if p.is_file()} - {"SHA256SUMS"}
        unlisted = sorted(present - set(listed))
        if unlisted:
            raise DatasetError(f"{self.root / unlisted[0]}: not listed in SHA256SUMS")
        for name, digest in sorted(listed.items()):
            path = self.root / name
            if not path.is_file() or hashlib.sha256(path.read_bytes()).hexdigest() != digest:
                raise DatasetError(f"{path}: {'missing' if not path.is_file() else 'SHA-256 differs from SHA256SUMS'}"
                                   f" (the exported dataset is altered or incomplete)")


def stacked(df: pd.DataFrame, column: str) -> np.ndarray:
    """The fixed-length array column ``column`` of ``df`` as one (rows, n) float64 array."""
    cells = df[column].to_numpy()
    return np.stack([np.asarray(v, np.float64) for v in cells]) if len(cells) else np.empty((0, 0))
