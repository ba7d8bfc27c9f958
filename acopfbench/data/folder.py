"""Reading an exported dataset folder (:mod:`acopfbench.data.export`) with pyarrow and pandas only:
its record (``dataset.json``), its checksums, and its tables per split.  Imports neither casadi
nor the solver stack, so the training views (:mod:`acopfbench.learning.folder_dataset`) and the
import back (:mod:`acopfbench.data.imported`) share it.

:meth:`ExportedFolder.verify` is the shipped ``check_labels.py``'s file check
(:func:`acopfbench.data.check_labels.check_files`): ``SHA256SUMS`` (optionally pinned by its own
SHA-256), every file inside the folder and listed with its digest, the digests that ``dataset.json``,
``croissant.json`` and the card record equal to it, rows and files per split as recorded.  It reads nothing but
``SHA256SUMS`` before every file is hashed; the network file is opened only after it
(:meth:`ExportedFolder.network_path`)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from acopfbench.core.errors import DatasetError
from acopfbench.data import check_labels as checks


class ExportedFolder:
    """One exported dataset folder: ``info`` (its ``dataset.json``) and its Parquet tables."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        path = self.root / "dataset.json"
        if not self.root.is_dir():
            raise DatasetError(f"{self.root}: {'not a folder' if self.root.exists() else 'no such folder'} (an "
                               f"exported dataset is the folder `acopfbench-export ... export.dir=...` writes)")
        if path.is_symlink() or not path.is_file():
            raise DatasetError(f"{self.root}: no dataset.json, so not an exported acopfbench dataset "
                               f"(`acopfbench-export case=... export.dir=...` writes one)")
        try:
            self.info = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise DatasetError(f"{path}: not valid JSON ({type(exc).__name__})") from None
        if not isinstance(self.info, dict) or self.info.get("format") != "acopfbench-export":
            fmt = self.info.get("format") if isinstance(self.info, dict) else None
            raise DatasetError(f"{path}: format {fmt!r}, expected 'acopfbench-export'")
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

    def verify(self, sha256: str | None = None) -> None:
        """:class:`DatasetError` (one line) naming the first file that fails the export's file check
        (:func:`acopfbench.data.check_labels.check_files`: missing, unlisted, a digest that differs
        from ``SHA256SUMS`` or from ``dataset.json``/``croissant.json``, rows or files per split not
        as recorded, a path or link out of the folder); ``sha256``: the SHA-256 ``SHA256SUMS`` must
        have (``data.source_sha256``), checked first."""
        if sha256 is not None:
            self.check_pin(sha256, "data.source_sha256")
        try:
            problems = checks.check_files(self.root, sha256)
        except checks.CheckStop as exc:
            raise DatasetError(f"{self.root}: {exc}") from None
        if problems:
            more = f" (and {len(problems) - 1} more; `python check_labels.py` in the folder lists them)" \
                if len(problems) > 1 else ""
            raise DatasetError(f"{self.root}/{problems[0]} (the exported dataset is altered or incomplete){more}")

    def check_pin(self, sha256: str, key: str = "sha256") -> None:
        """:class:`DatasetError` unless ``SHA256SUMS`` has the SHA-256 ``sha256`` (the digest the
        exporter printed, pinned by the caller as ``key``)."""
        path = self.root / "SHA256SUMS"
        if path.is_symlink() or not path.is_file():
            raise DatasetError(f"{self.root}: no SHA256SUMS (or not a plain file), so {key} cannot be checked")
        have = checks.sha256_file(path)
        if have != sha256.strip().lower():
            raise DatasetError(f"{path}: SHA-256 {have} differs from {key}={sha256.strip().lower()}: not the folder "
                               f"that digest was published for")

    def network_path(self) -> Path:
        """The folder's network file, as ``dataset.json`` names it: :class:`DatasetError` unless that
        is a plain file inside the folder (no absolute path, ``..`` or link out of it)."""
        net = self.info.get("network")
        rel = net.get("file") if isinstance(net, dict) else None
        path = self.root / rel if isinstance(rel, str) and checks.inside(rel) else None
        real = self.root.resolve()
        if path is None or not path.is_file() or real not in [path.resolve(), *path.resolve().parents]:
            raise DatasetError(f"{self.root}/dataset.json: its network file is not a file inside the folder")
        return path


def stacked(df: pd.DataFrame, column: str) -> np.ndarray:
    """The fixed-length array column ``column`` of ``df`` as one (rows, n) float64 array."""
    cells = df[column].to_numpy()
    return np.stack([np.asarray(v, np.float64) for v in cells]) if len(cells) else np.empty((0, 0))
