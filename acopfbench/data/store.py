"""The on-disk store of one labelled dataset: its files, their integrity, and the folder's lock.

A dataset folder ``<cache>/<case>-<key>/`` holds ``meta.json``, ``branches.npz`` and
``branches.json`` (the nominal optima), the Parquet shards ``shard-NNNNN.samples.parquet`` /
``shard-NNNNN.solutions.parquet`` and the Lagrangian-target files
``shard-NNNNN.lag-<variant>-<vkey>.parquet``, and ``manifest.json`` (with its journal,
:mod:`acopfbench.data.manifest`).

**Integrity.** Every file is written to a temporary name owned by its writer
(``<name>.tmp-<pid>-<token>``) and renamed, then its SHA-256 and size are recorded in the
manifest (one line appended to its journal under an ``fcntl`` lock, folded into ``manifest.json``,
which carries the SHA-256 of its own entries, as the journal grows: :mod:`acopfbench.data.manifest`).  Parquet files are written with
page checksums (CRC32).  A file is used only when it is listed in the manifest with its size and
hash: the bytes are read once, hashed, and only then parsed (Parquet with page checksum
verification).  So flipped bytes, a truncated file, a valid Parquet file rewritten with other
values, or a file the manifest does not know are all refused (:meth:`DatasetStore.problem` says
why).

**Concurrency.** A build holds an exclusive ``fcntl`` lock on ``.lock`` for its whole duration
(:meth:`DatasetStore.locked`); a second build of the same folder waits, then finds the files
complete.  Temporary files are removed by their owner only, except stale ones (of a killed build)
which are removed by the lock holder, i.e. when no other build runs.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import io
import json
import logging
import os
import secrets
import tempfile
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from acopfbench.core.errors import CacheIntegrityError
from acopfbench.data.manifest import MANIFEST, Manifest, sha256

log = logging.getLogger(__name__)

LOCK = ".lock"


class DatasetStore:
    """One dataset's directory (see the module docstring)."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self._manifest = Manifest(self.root)

    # -- paths -----------------------------------------------------------------------------------

    def shard_paths(self, shard: int) -> tuple[Path, Path]:
        return (self.root / f"shard-{shard:05d}.samples.parquet", self.root / f"shard-{shard:05d}.solutions.parquet")

    def variant_path(self, shard: int, variant: str, vkey: str) -> Path:
        return self.root / f"shard-{shard:05d}.lag-{variant}-{vkey}.parquet"

    def has_shard(self, shard: int) -> bool:
        """Both label files of ``shard`` present and verified."""
        return all(self.problem(p) is None for p in self.shard_paths(shard))

    def has_variant(self, shard: int, variant: str, vkey: str) -> bool:
        return self.problem(self.variant_path(shard, variant, vkey)) is None

    # -- folder, lock, temporary files -----------------------------------------------------------

    def writable(self) -> bool:
        """Whether files can be created in the folder (probed by creating one: permissions, a
        read-only mount and ACLs all count)."""
        try:
            fd, probe = tempfile.mkstemp(prefix=".write-probe-", dir=self.root)
        except OSError:
            return False
        os.close(fd)
        os.unlink(probe)
        return True

    @contextlib.contextmanager
    def locked(self, exclusive: bool = True):
        """Hold the folder's lock: exclusive for a build (created if absent), shared for a reader
        of a read-only folder (skipped when the lock file does not exist there)."""
        path = self.root / LOCK
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666) if exclusive else os.open(path, os.O_RDONLY)
        except FileNotFoundError:
            if exclusive:
                raise
            yield
            return
        try:
            mode = fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH
            try:
                fcntl.flock(fd, mode | fcntl.LOCK_NB)
            except OSError as exc:
                if exc.errno not in (errno.EAGAIN, errno.EACCES):
                    raise
                log.info("%s: another process is building this dataset; waiting for its lock", self.root)
                fcntl.flock(fd, mode)
            yield
        finally:
            os.close(fd)  # releases the lock

    def remove_stale_tmp(self) -> list[Path]:
        """Remove the temporary files of killed writers.  Call only while holding the exclusive
        lock: then no other build, hence no other owner of a temporary file, is running."""
        removed = []
        for tmp in self.root.glob("*.tmp-*"):
            tmp.unlink(missing_ok=True)
            removed.append(tmp)
        if removed:
            log.info("%s: removed %d temporary file(s) of an interrupted build", self.root, len(removed))
        return removed

    def _write_bytes(self, name: str, data: bytes) -> None:
        """Write ``name`` atomically (own temporary file, then rename) and record it in the manifest."""
        tmp = self.root / f"{name}.tmp-{os.getpid()}-{secrets.token_hex(4)}"
        try:
            with open(tmp, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.root / name)  # atomic: a file is either complete or absent
        finally:
            tmp.unlink(missing_ok=True)  # only on failure: our own file, never another writer's
        self._record(name, {"sha256": sha256(data), "bytes": len(data)})

    # -- manifest ----------------------------------------------------------------------------------

    def manifest(self) -> dict:
        """name -> {"sha256", "bytes"} (:class:`~acopfbench.data.manifest.Manifest`: manifest.json and
        its journal; empty when manifest.json is damaged)."""
        return self._manifest.entries()

    def manifest_problem(self) -> str | None:
        return self._manifest.read_file()[1]

    def compact_manifest(self) -> None:
        """Fold the manifest's journal into manifest.json (at the end of a build)."""
        self._manifest.compact()

    def _record(self, name: str, entry: dict) -> None:
        """Add one file's entry to the manifest (one journal line: linear in the number of files)."""
        self._manifest.record(name, entry)

    # -- verification --------------------------------------------------------------------------------

    def _check_bytes(self, path: Path, data: bytes) -> str | None:
        entry = self.manifest().get(path.name)
        if entry is None:
            return f"not listed in {MANIFEST}"
        if len(data) != entry.get("bytes"):
            return f"{len(data)} bytes, {MANIFEST} records {entry.get('bytes')} (truncated or rewritten)"
        if sha256(data) != entry.get("sha256"):
            return f"SHA-256 differs from the one recorded in {MANIFEST} (altered content)"
        return None

    def _verified(self, path: Path) -> tuple[bytes | None, str | None]:
        """The bytes of ``path`` and why they cannot be used ("missing", not in the manifest, size or
        hash mismatch; None when verified)."""
        try:
            data = Path(path).read_bytes()
        except FileNotFoundError:
            return None, "missing"
        return data, self._check_bytes(Path(path), data)

    def problem(self, path: Path) -> str | None:
        """Why ``path`` cannot be used, or None when it is verified."""
        return self._verified(path)[1]

    def read_bytes(self, path: Path) -> bytes:
        """The bytes of ``path``, verified against the manifest (else :class:`CacheIntegrityError`)."""
        data, why = self._verified(path)
        if why:
            raise CacheIntegrityError(f"{path}: {why}")
        return data

    def _decode(self, path: Path, decode, what: str, errors: tuple):
        """``decode(bytes)`` of the verified file ``path``; a decoding error (one of ``errors``) is a
        :class:`CacheIntegrityError` saying the file is ``what``."""
        data = self.read_bytes(path)
        try:
            return decode(data)
        except errors as exc:
            raise CacheIntegrityError(f"{path}: {what} ({exc})") from None

    # -- typed files ---------------------------------------------------------------------------------

    def write_frame(self, df: pd.DataFrame, path: Path, extra_meta: dict | None = None) -> None:
        """Write one Parquet file (page checksums on) atomically, the dataset's metadata attached
        under ``b"acopfbench"``."""
        meta = self.read_meta() if (self.root / "meta.json").exists() else {}
        meta.update(extra_meta or {})
        table = pa.Table.from_pandas(df, preserve_index=False)
        table = table.replace_schema_metadata({**(table.schema.metadata or {}),
                                               b"acopfbench": json.dumps(meta, default=str).encode()})
        buf = io.BytesIO()
        pq.write_table(table, buf, write_page_checksum=True)
        self._write_bytes(Path(path).name, buf.getvalue())

    def read_frame(self, path: Path) -> pd.DataFrame:
        """A verified Parquet file (hash first, then the page checksums while decoding)."""
        return self._decode(path, lambda b: pq.read_table(pa.BufferReader(b), page_checksum_verification=True)
                            .to_pandas(), "unreadable Parquet", (OSError, pa.ArrowException))

    def write_shard(self, shard: int, samples: pd.DataFrame, solutions: pd.DataFrame) -> None:
        for df, path in zip((samples, solutions), self.shard_paths(shard)):
            self.write_frame(df, path)

    def write_json(self, name: str, obj) -> None:
        self._write_bytes(name, json.dumps(obj, indent=2, sort_keys=True, default=str).encode())

    def read_json(self, name: str):
        return self._decode(self.root / name, json.loads, "not valid JSON", (ValueError,))

    def read_meta(self) -> dict:
        return self.read_json("meta.json")

    def write_npz(self, name: str, arrays: dict) -> None:
        import numpy as np
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        self._write_bytes(name, buf.getvalue())

    def read_npz(self, name: str) -> dict:
        import numpy as np

        def arrays(b: bytes) -> dict:
            with np.load(io.BytesIO(b)) as z:
                return {k: z[k] for k in z.files}
        return self._decode(self.root / name, arrays, "unreadable npz", (OSError, ValueError))

    def read(self, shards, variants: dict[str, str] | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
        """Samples and solutions of ``shards``, with the Lagrangian targets of ``variants``
        (variant -> key) joined on (sample, branch); every file verified."""
        shards = list(shards)
        s = [self.read_frame(self.shard_paths(k)[0]) for k in shards]
        o = [self.read_frame(self.shard_paths(k)[1]) for k in shards]
        sol = pd.concat(o, ignore_index=True)
        for v, vk in (variants or {}).items():
            lag = pd.concat([self.read_frame(self.variant_path(k, v, vk)) for k in shards], ignore_index=True)
            sol = sol.merge(lag, on=["sample", "branch"], how="left", validate="one_to_one")
        return pd.concat(s, ignore_index=True), sol
