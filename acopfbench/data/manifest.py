"""A dataset folder's manifest: each file's SHA-256 and size, recorded in time linear in the number of
files.

``manifest.json`` holds the entries with the SHA-256 of its own entries (``digest``); the entries
recorded since it was last written are appended to the journal ``.manifest.journal``, one line
each (the entry and the SHA-256 of its own text), under an ``fcntl`` lock on ``.manifest.lock``
(workers of one build record concurrently).  Recording a file appends one line; when the journal
has grown past the size of ``manifest.json`` (and at the end of a build, :meth:`Manifest.compact`)
the entries are folded into a new ``manifest.json`` (written to a temporary name and renamed) and
the journal emptied, so every entry is rewritten O(1) times on average: 3000 files are recorded in
a few seconds where rewriting the whole manifest per file took minutes.  Readers read
``manifest.json`` and the journal once, then only the journal's new lines.  A journal line that
does not verify (a killed writer's partial line, flipped bytes) is ignored with a warning: its
file is then not listed, hence not used, and rebuilt.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import logging
import os
import secrets
from pathlib import Path

log = logging.getLogger(__name__)

MANIFEST = "manifest.json"
JOURNAL = ".manifest.journal"
MANIFEST_LOCK = ".manifest.lock"
MANIFEST_FORMAT = 1
#: The journal is folded into manifest.json once it is larger than this and than manifest.json.
COMPACT_MIN_BYTES = 1 << 16


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def entries_digest(files: dict) -> str:
    return sha256(json.dumps(files, sort_keys=True).encode())


def _line(name: str, entry: dict) -> bytes:
    """One journal line: the SHA-256 of the entry's JSON text, a blank, that text."""
    body = json.dumps([name, entry], sort_keys=True).encode()
    return sha256(body).encode() + b" " + body + b"\n"


def _parse_line(raw: bytes) -> tuple[str, dict] | None:
    """(name, entry) of one journal line, or None when it does not verify."""
    check, _, body = raw.partition(b" ")
    if sha256(body).encode() != check:
        return None
    try:
        name, entry = json.loads(body)
        return str(name), dict(entry)
    except (ValueError, TypeError):
        return None


class Manifest:
    """The manifest of the dataset folder ``root`` (see the module docstring)."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self._paths = {k: os.path.join(self.root, k) for k in (MANIFEST, JOURNAL, MANIFEST_LOCK)}
        self._state: tuple | None = None  # (manifest.json stamp, journal inode, offset read, entries)
        self._damaged_reported = False

    # -- reading ---------------------------------------------------------------------------------------

    def read_file(self) -> tuple[dict, str | None]:
        """(entries of manifest.json, why it is unusable or None)."""
        try:
            raw = (self.root / MANIFEST).read_bytes()
        except FileNotFoundError:
            return {}, None
        try:
            doc = json.loads(raw)
            files = doc["files"]
            if doc.get("format") != MANIFEST_FORMAT or doc.get("digest") != entries_digest(files):
                return {}, "its entries do not match its digest"
            return files, None
        except (ValueError, KeyError, TypeError) as exc:
            return {}, f"not a valid manifest ({type(exc).__name__}: {exc})"

    def _manifest_stamp(self):
        """manifest.json's (mtime, size, inode), or None where it is absent."""
        try:
            st = os.stat(self._paths[MANIFEST])
        except FileNotFoundError:
            return None
        return st.st_mtime_ns, st.st_size, st.st_ino

    def _journal_stamp(self) -> tuple:
        """The journal's (inode, size); (None, 0) where it is absent."""
        try:
            st = os.stat(self._paths[JOURNAL])
        except FileNotFoundError:
            return None, 0
        return st.st_ino, st.st_size

    def entries(self) -> dict:
        """name -> {"sha256", "bytes"}: manifest.json's entries (none when it is damaged) updated
        with the journal's; only the journal's new lines are read when manifest.json is unchanged."""
        m = self._manifest_stamp()
        j_ino, j_size = self._journal_stamp()
        st = self._state
        if st is not None and st[0] == m and st[1] == j_ino and st[2] <= j_size:
            if st[2] == j_size:
                return st[3]
            files = st[3]  # updated in place: read-only to callers, discarded when a full read follows
            offset = self._read_journal(files, st[2])
            if self._manifest_stamp() == m:  # not compacted meanwhile (it replaces manifest.json first)
                self._state = (m, j_ino, offset, files)
                return files
        with self._lock(exclusive=False):
            return self._load()

    def _load(self) -> dict:
        """Read manifest.json and the whole journal (the caller holds the lock)."""
        m, (j_ino, _) = self._manifest_stamp(), self._journal_stamp()
        files, why = self.read_file()
        if why and not self._damaged_reported:
            log.warning("%s is damaged (%s): no file of this dataset can be verified against it",
                        self.root / MANIFEST, why)
            self._damaged_reported = True
        self._state = (m, j_ino, self._read_journal(files, 0), files)
        return files

    def _read_journal(self, files: dict, offset: int) -> int:
        """Apply the complete journal lines from byte ``offset`` to ``files``; the offset after them."""
        try:
            fd = os.open(self._paths[JOURNAL], os.O_RDONLY)
        except FileNotFoundError:
            return offset
        try:
            chunks = []
            while True:
                chunk = os.pread(fd, 1 << 20, offset + sum(len(c) for c in chunks))
                if not chunk:
                    break
                chunks.append(chunk)
        finally:
            os.close(fd)
        data = b"".join(chunks)
        end = data.rfind(b"\n") + 1  # a line being written is read next time
        for raw in data[:end].splitlines():
            parsed = _parse_line(raw)
            if parsed is None:
                log.warning("%s: a line that does not verify is ignored (its file is not used)", self.root / JOURNAL)
                continue
            files[parsed[0]] = parsed[1]
        return offset + end

    # -- writing -------------------------------------------------------------------------------------

    @contextlib.contextmanager
    def _lock(self, exclusive: bool = True):
        """The manifest's lock: exclusive for a writer (created if absent), shared for a reader
        (skipped where the lock file does not exist or cannot be opened: a read-only folder)."""
        try:
            fd = os.open(self._paths[MANIFEST_LOCK], os.O_RDWR | os.O_CREAT if exclusive else os.O_RDONLY, 0o666)
        except OSError:
            if exclusive:
                raise
            yield
            return
        try:
            fcntl.flock(fd, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
            yield
        finally:
            os.close(fd)

    def record(self, name: str, entry: dict) -> None:
        """Add one file's entry: one journal line appended under the lock (folded into
        manifest.json when the journal has outgrown it)."""
        line = _line(name, entry)
        with self._lock():
            fd = os.open(self._paths[JOURNAL], os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
            try:
                os.write(fd, line)  # one write of one line
                j_size = os.fstat(fd).st_size
            finally:
                os.close(fd)
            if j_size > COMPACT_MIN_BYTES:
                m = self._manifest_stamp()
                if j_size > (m[1] if m else 0):
                    self._compact_locked()

    def compact(self) -> None:
        """Fold the journal into a new manifest.json and empty it; nothing is written where the
        journal is empty and manifest.json is whole (a finished dataset that is only read)."""
        with self._lock():
            if self._journal_stamp()[1] == 0 and self.read_file()[1] is None and (self.root / MANIFEST).exists():
                return
            self._compact_locked()

    def _compact_locked(self) -> None:
        files = dict(self._load())
        doc = {"format": MANIFEST_FORMAT, "files": dict(sorted(files.items())), "digest": entries_digest(files)}
        tmp = self.root / f"{MANIFEST}.tmp-{os.getpid()}-{secrets.token_hex(4)}"
        try:
            tmp.write_text(json.dumps(doc, sort_keys=True))  # no indent: CPython's fast encoder
            os.replace(tmp, self.root / MANIFEST)
        finally:
            tmp.unlink(missing_ok=True)
        with open(self._paths[JOURNAL], "wb"):
            pass  # emptied: its entries are in manifest.json (a crash before this only repeats them)
        self._state = None
