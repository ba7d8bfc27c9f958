"""MLflow tracking of runs and sweeps (MLflow 3, sqlite store by default).

Each run carries MLflow's standard tags (``mlflow.user``, ``mlflow.source.name``/``type``,
``mlflow.source.git.commit``, ``mlflow.runName``; a sweep's jobs ``mlflow.parentRunId``), the git
tree's dirty flag, and logs its params (the flattened config, the IPOPT options, package version,
dataset cache key, and the environment: ``env.*`` package versions, IPOPT and MUMPS, CPU model,
cores, thread settings), its metrics as they are produced (training curves per epoch with their
steps, stage times; then those of ``metrics.json``), and artifacts (resolved config, per-instance
results, weights, logs); the tags and the environment come from :mod:`acopfbench.tracking.provenance`.
A Hydra multirun is one parent run (:mod:`acopfbench.tracking.sweep_parent`; its id is kept in the sweep
directory, :data:`PARENT_FILE`) with one child run per job.  Calls are retried when
sqlite reports a lock, so parallel jobs writing to one store lose no run.  Before MLflow opens a
store it is checked (:mod:`acopfbench.tracking.store_check`): a sqlite path that is a folder, a
file that is not sqlite, a truncated or damaged one, another program's database, a tracking server
that does not answer.  When the store cannot be reached or is refused, the run still writes its own
run directory, and :class:`Tracker` says so once, in one line, and turns itself off.

How one tracked job starts and ends (FINISHED, FAILED, KILLED): :mod:`acopfbench.bench.tracked_job`.
"""

from __future__ import annotations

import contextlib
import functools
import json
import logging
import sys
import time
from pathlib import Path

from acopfbench.core.errors import TrackingStoreError
from acopfbench.tracking.store_check import check_store, sqlite_path

log = logging.getLogger(__name__)

PARENT_FILE = "mlflow_parent_run_id"
SUMMARY_FILE = "summary.csv"
_WARNED = False
_UNREACHABLE: set[str] = set()  # stores found unreachable in this process: not tried again


@contextlib.contextmanager
def _store_lock(uri: str):
    """Serialise MLflow's creation and migration of a sqlite store's tables across processes
    (alembic's migrations are not safe against a second process doing the same)."""
    if not uri.startswith("sqlite:///"):
        yield
        return
    import fcntl
    db = Path(uri[len("sqlite:///"):])
    db.parent.mkdir(parents=True, exist_ok=True)
    with open(db.with_name(db.name + ".lock"), "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _retry(fn, *args, tries: int = 20, **kw):
    delay = 0.05
    for k in range(tries):
        try:
            return fn(*args, **kw)
        except Exception as exc:  # sqlite "database is locked" surfaces as MlflowException/OperationalError
            msg = str(exc).lower()
            if k == tries - 1 or not ("locked" in msg or "busy" in msg):
                raise
            time.sleep(delay)
            delay = min(1.0, delay * 2)


# what alembic raises when a second process migrates the same new sqlite store at the same moment
# (the mlflow ui opened beside a first run, a script polling the store): the migration of one of
# them fails part way; once the other has finished, opening the store again succeeds
MIGRATION_WAIT_S = 1.0  # the first wait before opening such a store again (then 2, 3, ... times it)
_MIGRATION_RACE = ("alembic", "already exists", "duplicate column", "expected to match one row")


#: what sqlite says of a file that is damaged (no race: opening it again cannot help)
_DAMAGED = ("database disk image is malformed", "file is not a database", "file is encrypted")


def _damaged(exc: Exception) -> bool:
    return any(k in str(exc).lower() for k in _DAMAGED)


def _migration_race(exc: Exception) -> bool:
    text = f"{type(exc).__module__}.{type(exc).__name__}: {exc}".lower()
    return not _damaged(exc) and any(k in text for k in _MIGRATION_RACE)


def _forget_engine(uri: str) -> None:
    """Drop MLflow's cached SQLAlchemy engine for ``uri`` (a class-level map in MLflow 3): after a
    migration that failed part way, its pooled connection keeps failing in this process, while a
    new one opens the store that the other process has finished migrating."""
    try:
        from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore
        engine = getattr(SqlAlchemyStore, "_engine_map", {}).pop(uri, None)
        if engine is not None:
            engine.dispose()
    except Exception:  # noqa: BLE001 - a later MLflow without the map: the retry still runs
        log.debug("could not drop the cached engine of %s", uri, exc_info=True)


def _open_store(uri: str, name: str, tries: int = 6):
    """A client of the store at ``uri`` and ``client.get_experiment_by_name(name)``: the calls that
    create or migrate the store's tables, retried (on a new engine) while another process is
    migrating the same store (see :data:`_MIGRATION_RACE`)."""
    from mlflow.tracking import MlflowClient
    for k in range(tries):
        try:
            client = MlflowClient(tracking_uri=uri)
            return client, _retry(client.get_experiment_by_name, name)
        except Exception as exc:
            if _damaged(exc) and (db := sqlite_path(uri)) is not None:
                raise TrackingStoreError(f"the MLflow store {db} is a damaged sqlite database (sqlite: "
                                         f"{next(k for k in _DAMAGED if k in str(exc).lower())}); restore it "
                                         "from a copy or move it aside") from None
            if k == tries - 1 or not _migration_race(exc):
                raise
            log.debug("store being migrated by another process (%s); retrying", exc)
            _forget_engine(uri)
            time.sleep(MIGRATION_WAIT_S * (k + 1))


def flatten(d, prefix: str = "") -> dict:
    out = {}
    for k, v in (d or {}).items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = json.dumps(v) if isinstance(v, (list, tuple)) else v
    return out


def _artifact_root(uri: str, artifact_location: str | None) -> str | None:
    if artifact_location:
        return Path(artifact_location).resolve().as_uri()
    if uri.startswith("sqlite:///"):
        db = Path(uri[len("sqlite:///"):])
        return (db.resolve().parent / "mlartifacts").as_uri()
    return None


# the MLflow UI opens an experiment in its classic training view, not the GenAI one
EXPERIMENT_KIND_TAG, EXPERIMENT_KIND = "mlflow.experimentKind", "custom_model_development"


def _logs_to_stderr() -> bool:
    """Whether a warning logged here reaches stderr: a root handler writing to stderr, or none at
    all (then logging's last-resort handler writes it there)."""
    root = logging.getLogger().handlers
    return not root and not log.handlers or any(getattr(h, "stream", None) is sys.stderr for h in root)


def _guarded(method):
    """A :class:`Tracker` call made only while tracking is on and a run is open; any error of the
    store turns tracking off for the process (:meth:`Tracker._off`) instead of failing the run."""
    @functools.wraps(method)
    def call(self, *args, **kw):
        if not (self.enabled and self.run_id):
            return None
        try:
            return method(self, *args, **kw)
        except Exception as exc:
            self._off(exc)
            return None
    return call


class Tracker:
    """A thin MLflow client for one run; every method is a no-op once tracking is off.

    :meth:`sink` is a :func:`acopfbench.core.progress.metric_sink`: metrics reported during the run are
    buffered with their own timestamps and steps and sent at most every ``flush_s`` seconds (and
    by :meth:`flush` / :meth:`end`)."""

    flush_s = 2.0

    def __init__(self, enabled: bool, uri: str, experiment: str, artifact_location: str | None = None):
        self.enabled = enabled and uri not in _UNREACHABLE
        self.uri, self.experiment_name = uri, experiment
        self.run_id = None
        self.client = None
        self._pending: list = []
        self._last_flush = time.monotonic()
        if self.enabled:
            self._connect(artifact_location)

    def _off(self, exc: Exception) -> None:
        global _WARNED
        if not _WARNED:
            # stderr as well as the log: the warning must be seen whatever the logging setup
            hint = ""
            if _migration_race(exc) and self.uri.startswith("sqlite:///"):
                hint = (f" Its tables were left half-migrated, most likely by two processes creating the "
                        f"store at once: move {self.uri[len('sqlite:///'):]} aside and run again.")
            if isinstance(exc, TrackingStoreError):  # our own check: its message says what is wrong
                detail = " ".join(str(exc).split())
            else:
                detail = f"{type(exc).__name__}: {(str(exc).splitlines() or [''])[0][:200]}"
            msg = (f"MLflow tracking at {self.uri} is unreachable ({detail}); the run directory still holds "
                   f"every result.{hint} Set tracking.enabled=false to silence this.")
            log.warning(msg)
            if not _logs_to_stderr():
                print(f"[acopfbench] {msg}", file=sys.stderr)
            _WARNED = True
        _UNREACHABLE.add(self.uri)
        self.enabled = False

    def _connect(self, artifact_location):
        try:
            import mlflow.tracking  # noqa: F401  (imported first: it configures its loggers afresh)
            # the store's creation and migration messages are not the run's news (set after mlflow's
            # import, which configures its loggers afresh)
            logging.getLogger("alembic").setLevel(logging.WARNING)
            logging.getLogger("mlflow.store.db.utils").setLevel(logging.WARNING)
            db = sqlite_path(self.uri)
            if db is None or db.is_dir():
                # a server: one quick probe, not MLflow's minutes of HTTP retries; a folder: refused
                # before a lock file is made beside it
                check_store(self.uri, for_writing=True)
            with _store_lock(self.uri):
                if db is not None:  # a foreign or damaged file: refused at once, under the creation lock (MLflow
                    check_store(self.uri, for_writing=True)  # would write its tables into another program's file)
                self.client, exp = _open_store(self.uri, self.experiment_name)
                if exp is None:
                    try:
                        self.experiment_id = _retry(self.client.create_experiment, self.experiment_name,
                                                    artifact_location=_artifact_root(self.uri, artifact_location),
                                                    tags={EXPERIMENT_KIND_TAG: EXPERIMENT_KIND})
                    except Exception:  # created concurrently by another job
                        self.experiment_id = _retry(self.client.get_experiment_by_name,
                                                    self.experiment_name).experiment_id
                elif exp.tags.get(EXPERIMENT_KIND_TAG) is None:
                    self.experiment_id = exp.experiment_id
                    _retry(self.client.set_experiment_tag, exp.experiment_id, EXPERIMENT_KIND_TAG, EXPERIMENT_KIND)
                else:
                    self.experiment_id = exp.experiment_id
        except Exception as exc:
            self._off(exc)

    def start(self, run_name: str, tags: dict | None = None, parent_id: str | None = None) -> str | None:
        if not self.enabled:
            return None
        tags = dict(tags or {})
        if parent_id:
            tags["mlflow.parentRunId"] = parent_id
        try:
            run = _retry(self.client.create_run, self.experiment_id, run_name=run_name, tags=tags)
            self.run_id = run.info.run_id
        except Exception as exc:
            self._off(exc)
        return self.run_id

    def _batch(self, metrics=None, params=None, ts: int | None = None):
        from mlflow.entities import Metric, Param
        ts = int(time.time() * 1000) if ts is None else ts
        ms = [m if isinstance(m, Metric) else Metric(m[0], float(m[1]), ts, m[2]) for m in (metrics or [])]
        ps = [Param(k, str(v)[:6000]) for k, v in (params or {}).items()]
        for i in range(0, max(len(ms), len(ps), 1), 500):
            _retry(self.client.log_batch, self.run_id, metrics=ms[i:i + 500], params=ps[i:i + 500])

    @_guarded
    def log_params(self, params: dict) -> None:
        self._batch(params=params)

    @_guarded
    def log_metrics(self, metrics: dict, step: int = 0) -> None:
        self._batch(metrics=[(k, float("nan") if v is None else float(v), step) for k, v in metrics.items()
                             if v is None or isinstance(v, (int, float))])

    @_guarded
    def log_curves(self, curves) -> None:
        if curves is None or not len(curves):
            return
        vals = []
        for r in curves.itertuples():
            vals.append((f"curve.{r.model}.train_loss", r.train_loss, int(r.epoch)))
            if r.val_loss == r.val_loss:
                vals.append((f"curve.{r.model}.val_loss", r.val_loss, int(r.epoch)))
        self._batch(metrics=vals)

    @_guarded
    def sink(self, metrics: dict, step: int | None, ts: int) -> None:
        """Buffer metrics reported now (``progress.emit_metrics``); sent every ``flush_s`` seconds."""
        from mlflow.entities import Metric
        self._pending += [Metric(k, v, ts, 0 if step is None else int(step)) for k, v in metrics.items()]
        if time.monotonic() - self._last_flush >= self.flush_s:
            self.flush()

    def flush(self) -> None:
        self._last_flush = time.monotonic()
        if self._pending:
            self._send_pending()

    @_guarded
    def _send_pending(self) -> None:
        pending, self._pending = self._pending, []
        self._batch(metrics=pending)

    @_guarded
    def log_artifacts(self, path: str | Path) -> None:
        _retry(self.client.log_artifacts, self.run_id, str(path))

    @_guarded
    def set_tag(self, key: str, value) -> None:
        _retry(self.client.set_tag, self.run_id, key, str(value))

    @_guarded
    def log_artifacts_to(self, path: str | Path, artifact_path: str) -> None:
        """The files under ``path`` as artifacts in the folder ``artifact_path`` of the run."""
        _retry(self.client.log_artifacts, self.run_id, str(path), artifact_path)

    @_guarded
    def log_artifact(self, path: str | Path, artifact_path: str | None = None) -> None:
        _retry(self.client.log_artifact, self.run_id, str(path), artifact_path)

    def end(self, status: str = "FINISHED") -> None:
        self.flush()
        self._terminate(status)

    @_guarded
    def _terminate(self, status: str) -> None:
        _retry(self.client.set_terminated, self.run_id, status=status)


def parent_run_id() -> str | None:
    """The sweep's parent run id when running inside a Hydra multirun job."""
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode
        hc = HydraConfig.get()
        if hc.mode != RunMode.MULTIRUN:
            return None
        f = Path(hc.sweep.dir) / PARENT_FILE
        return f.read_text().strip() if f.exists() else None
    except Exception:
        return None
