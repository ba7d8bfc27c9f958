"""What an MLflow tracking store is before MLflow is handed it.

MLflow opens whatever a ``sqlite:///`` URI names and makes it a store: it retries a path it cannot
open (a folder) for about 106 s before its error, and it writes its tables into any file it can
open, an empty one or another program's sqlite database.  :func:`check_store` looks first, with
sqlite's own read-only open (``file:...?mode=ro``) and the file's 100-byte header, and raises a
:class:`~acopfbench.core.errors.TrackingStoreError` that names the file and what is wrong:

* for a run (``for_writing=True``, which may create the store): a folder, a file that is not
  sqlite, a truncated or damaged one, or a sqlite database of another program (tables, none of
  them MLflow's) is refused; an absent file, a 0-byte file (what sqlite itself reads as an empty
  database, and what a creation interrupted before its first table leaves) and a sqlite database
  without any table are a new store that MLflow initialises;
* for the report (``for_writing=False``, read-only: nothing may be written): moreover a 0-byte
  file, a database without MLflow's tables (:data:`MLFLOW_TABLES`), one that fails sqlite's
  ``quick_check`` (damaged pages) and a store that MLflow would change on opening (tables of its
  schema missing, no Default experiment) are refused;
* a tracking server (``http://``, ``https://``): one short request to its ``/health`` endpoint
  (:func:`probe_server`), instead of MLflow's minutes of HTTP retries against a server that is down.

Other URIs (MLflow's file store, other databases) are left to MLflow.
"""

from __future__ import annotations

import re
import sqlite3
import stat
from pathlib import Path
from urllib.parse import quote

from acopfbench.core.errors import TrackingStoreError

SQLITE_HEADER = b"SQLite format 3\x00"
#: The tables every MLflow sqlite store holds (the first migration creates them)
MLFLOW_TABLES = ("alembic_version", "experiments", "runs")
#: Seconds a tracking server has to answer the probe
PROBE_TIMEOUT_S = 5.0


def sqlite_path(uri: str) -> Path | None:
    """The file a ``sqlite:///`` URI names (relative to the working directory unless absolute);
    None for another URI or an in-memory database."""
    if not uri.startswith("sqlite:///"):
        return None
    path = uri[len("sqlite:///"):].split("?", 1)[0]
    return None if path in ("", ":memory:") else Path(path)


def _header_problem(path: Path) -> str | None:
    """What the file's 100-byte sqlite header says is wrong with it (None: nothing): not sqlite's
    magic string, or fewer bytes than the pages its header counts (a truncated copy)."""
    size = path.stat().st_size
    with open(path, "rb") as fh:
        head = fh.read(100)
    if not head.startswith(SQLITE_HEADER):
        return ("is not a sqlite database (it does not start with sqlite's header 'SQLite format 3'), "
                "so not an MLflow store")
    if len(head) < 100:
        return f"is truncated: {size} bytes, less than sqlite's 100-byte header"
    page = int.from_bytes(head[16:18], "big")
    page = 65536 if page == 1 else page
    pages = int.from_bytes(head[28:32], "big")
    valid = head[24:28] == head[92:96]  # the header's page count is valid where these counters agree
    if valid and pages and size < page * pages and not Path(f"{path}-wal").exists():
        return (f"is truncated: its header gives {pages} pages of {page} bytes ({page * pages} bytes) but the "
                f"file holds {size} bytes; restore it from a copy")
    return None


def _quick_check(path: Path) -> str | None:
    """sqlite's ``PRAGMA quick_check`` of ``path`` (every page read once, read-only): None where
    it passes, else its first finding."""
    con = sqlite3.connect(f"file:{quote(str(path.resolve()))}?mode=ro", uri=True, timeout=10)
    try:
        found = con.execute("PRAGMA quick_check(1)").fetchone()
    except sqlite3.Error as exc:
        return str(exc)
    finally:
        con.close()
    return None if found and found[0] == "ok" else str(found[0] if found else "no answer")


def _tables(path: Path, mode: str = "ro") -> tuple[list[str], str | None]:
    """The table names of the sqlite database ``path`` and what its header says is wrong
    (:func:`_header_problem`), both read under one read transaction: while it holds sqlite's
    shared lock no other process writes to the file, so a store that another job is writing to
    at that moment is never seen half-written.  ``mode``: sqlite's ``ro`` (nothing can be
    written) or ``rw`` (a run's store, which sqlite may recover from its journal; never created)."""
    con = sqlite3.connect(f"file:{quote(str(path.resolve()))}?mode={mode}", uri=True, timeout=10,
                          isolation_level=None)
    try:
        con.execute("BEGIN")
        rows = con.execute("SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%'")
        tables = sorted(r[0] for r in rows)
        return tables, _header_problem(path)
    finally:
        con.close()


def _listing(names: list[str], k: int = 6) -> str:
    return ", ".join(names[:k]) + (f", ... ({len(names)} tables)" if len(names) > k else "")


def check_sqlite_store(path: Path, *, for_writing: bool) -> str:
    """What the sqlite file ``path`` is as an MLflow store: ``'absent'``, ``'new'`` (0 bytes or no
    table: MLflow initialises it; only ``for_writing``) or ``'mlflow'``; a
    :class:`TrackingStoreError` for anything else (see the module's doc)."""
    where = f"the MLflow store {path}"
    try:
        st = path.stat()
    except FileNotFoundError:
        return "absent"
    except OSError as exc:
        raise TrackingStoreError(f"{where} cannot be read ({exc.strerror or exc})") from None
    if stat.S_ISDIR(st.st_mode):
        raise TrackingStoreError(f"{where} is a folder, not a sqlite file: name a file in it "
                                 f"(tracking.uri=sqlite:///{path / 'mlflow.db'})")
    if not stat.S_ISREG(st.st_mode):
        raise TrackingStoreError(f"{where} is not a regular file")
    if st.st_size == 0:
        if for_writing:
            return "new"
        raise TrackingStoreError(f"{where} is an empty file (0 bytes), not an MLflow store; the report reads "
                                 "a store and never creates one: name the store the runs wrote")
    try:
        with open(path, "rb") as fh:
            magic = fh.read(len(SQLITE_HEADER))
    except OSError as exc:
        raise TrackingStoreError(f"{where} cannot be read ({exc.strerror or exc})") from None
    if magic != SQLITE_HEADER:
        raise TrackingStoreError(f"{where} is not a sqlite database (it does not start with sqlite's header "
                                 "'SQLite format 3'), so not an MLflow store")
    try:
        tables, problem = _tables(path, "rw" if for_writing else "ro")
    except (sqlite3.Error, OSError) as exc:
        problem = _header_problem(path)  # a truncated file: say so rather than sqlite's words
        raise TrackingStoreError(f"{where} {problem}" if problem else
                                 f"{where} is a damaged sqlite database (sqlite: {exc}); restore it from a copy") from None
    if problem:
        raise TrackingStoreError(f"{where} {problem}")
    mlflow_tables = [t for t in MLFLOW_TABLES if t in tables]
    if for_writing:
        if tables and not mlflow_tables:
            raise TrackingStoreError(f"{where} is another program's sqlite database (tables: {_listing(tables)}), "
                                     "not an MLflow store; MLflow would add its tables to it: name another file")
        return "mlflow" if mlflow_tables else "new"
    if len(mlflow_tables) < len(MLFLOW_TABLES):
        missing = ", ".join(t for t in MLFLOW_TABLES if t not in tables)
        held = f"it holds {_listing(tables)}" if tables else "it holds no table"
        raise TrackingStoreError(f"{where} is a sqlite database but not an MLflow store (no table {missing}; "
                                 f"{held})")
    damage = _quick_check(path)  # a report must not read numbers from damaged pages
    if damage:
        raise TrackingStoreError(f"{where} is a damaged sqlite database (sqlite's quick_check: {' '.join(damage.split())[:200]}); "
                                 "restore it from a copy")
    return "mlflow"


def check_unchanged_on_open(path: Path) -> None:
    """Refuse (:class:`TrackingStoreError`) an MLflow sqlite store that MLflow would write to when
    a client opens it: where tables of its schema are missing (it would create or migrate them) or
    its Default experiment is gone (it would create it).  Read through a read-only connection."""
    import sqlalchemy

    ro = f"file:{quote(str(path.resolve()))}?mode=ro"
    engine = sqlalchemy.create_engine("sqlite://", creator=lambda: sqlite3.connect(ro, uri=True, timeout=10))
    try:
        try:
            from mlflow.store.db.utils import _all_tables_exist  # what MLflow's store asks on opening
        except ImportError:  # a later MLflow: MLflow's own open decides (the tables above are there)
            _all_tables_exist = None
        if _all_tables_exist is not None and not _all_tables_exist(engine):
            raise TrackingStoreError(
                f"the MLflow store {path} lacks tables of this MLflow's schema, which MLflow would create "
                "on opening it; the report opens stores read-only: upgrade it first "
                f"(mlflow db upgrade sqlite:///{path}, after a backup)")
        with engine.connect() as con:
            default = con.exec_driver_sql("SELECT 1 FROM experiments WHERE experiment_id = 0").first()
        if default is None:
            raise TrackingStoreError(
                f"the MLflow store {path} has no Default experiment (id 0), which MLflow would create on "
                "opening it; the report opens stores read-only")
    except sqlalchemy.exc.DBAPIError as exc:
        raise TrackingStoreError(f"the MLflow store {path} is a damaged sqlite database (sqlite: {exc.orig}); "
                                 "restore it from a copy") from None
    finally:
        engine.dispose()


def _reason(exc: BaseException) -> str:
    """A short reason of a failed request: the OS's words where there are some."""
    text = str(exc)
    m = re.search(r"\[Errno -?\d+\] ([^'\")]+)", text)
    if m:
        return m.group(1).strip()
    if "timed out" in text.lower() or "timeout" in type(exc).__name__.lower():
        return "no answer within the probe's timeout"
    return type(exc).__name__


def probe_server(uri: str, timeout: float = PROBE_TIMEOUT_S) -> None:
    """One request to the tracking server's ``/health`` (at most ``timeout`` seconds to connect
    and answer); :class:`TrackingStoreError` where it does not answer or answers with an error."""
    import requests
    url = uri.rstrip("/") + "/health"
    try:
        resp = requests.get(url, timeout=timeout)
    except requests.RequestException as exc:
        raise TrackingStoreError(f"no MLflow tracking server answers at {uri} ({_reason(exc)}; probe timeout "
                                 f"{timeout:g} s): start it (mlflow server ...) or name another tracking.uri") from None
    if resp.status_code != 200:
        raise TrackingStoreError(f"{url} answered HTTP {resp.status_code}: not an MLflow tracking server, or "
                                 "one that cannot serve")


def check_store(uri: str, *, for_writing: bool) -> str:
    """Check the store ``uri`` names before MLflow opens it (the module's doc): for a sqlite URI
    :func:`check_sqlite_store` (and, for reading, :func:`check_unchanged_on_open`), for a server
    :func:`probe_server`; returns ``'absent'``, ``'new'``, ``'mlflow'``, ``'server'`` or
    ``'unchecked'`` (another kind of URI)."""
    if uri.startswith(("http://", "https://")):
        probe_server(uri)
        return "server"
    path = sqlite_path(uri)
    if path is None:
        return "unchecked"
    state = check_sqlite_store(path, for_writing=for_writing)
    if state == "mlflow" and not for_writing:
        check_unchanged_on_open(path)
    return state


__all__ = ["check_store", "check_sqlite_store", "check_unchanged_on_open", "probe_server", "sqlite_path",
           "MLFLOW_TABLES", "SQLITE_HEADER"]
