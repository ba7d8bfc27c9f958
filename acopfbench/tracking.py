"""MLflow tracking of runs and sweeps (MLflow 3, sqlite store by default).

Each run carries MLflow's standard tags (``mlflow.user``, ``mlflow.source.name``/``type``,
``mlflow.source.git.commit``, ``mlflow.runName``; a sweep's jobs ``mlflow.parentRunId``), the git
tree's dirty flag, and logs its params (the flattened config, the IPOPT options, package version,
dataset cache key, and the environment: ``env.*`` package versions, IPOPT and MUMPS, CPU model,
cores, thread settings), its metrics as they are produced (training curves per epoch with their
steps, stage times; then those of ``metrics.json``), and artifacts (resolved config, per-instance
results, weights, logs).  A Hydra multirun is one parent run (created by :class:`SweepCallback`
when the sweep starts; its id is kept in the sweep directory) with one child run per job; when the
sweep ends the parent gets the sweep's summary table (``summary.csv``).  Calls are retried when
sqlite reports a lock, so parallel jobs writing to one store lose no run.  When the store cannot be
reached, the run still writes its own run directory, and :class:`Tracker` says so once and turns
itself off.

Interrupted runs: SIGINT (Ctrl-C) and SIGTERM (a scheduler's) raise :class:`Interrupted` in the
main thread once :func:`install_signal_handlers` ran; the run then ends as KILLED with what it had
finished logged, and the sweep's parent run, and any of its children left RUNNING, too.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import getpass
import json
import logging
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

from . import __version__
from .progress import Interrupted, install_signal_handlers, signal_received  # noqa: F401  (re-exported)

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


def _git(*args: str) -> str | None:
    """``git <args>`` in the package's own folder (its source checkout); None outside one."""
    try:
        out = subprocess.run(["git", *args], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent)
        return out.stdout.strip() if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def git_commit() -> str:
    return _git("rev-parse", "HEAD") or "unknown"


def git_dirty() -> bool | None:
    """Whether the package's checkout has uncommitted changes to tracked files (None: not a
    checkout, e.g. an installed wheel)."""
    out = _git("status", "--porcelain", "--untracked-files=no")
    return None if out is None else bool(out)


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


class Tracker:
    """A thin MLflow client for one run; every method is a no-op once tracking is off.

    :meth:`sink` is a :func:`acopfbench.progress.metric_sink`: metrics reported during the run are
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
            msg = (f"MLflow tracking at {self.uri} is unreachable ({type(exc).__name__}: "
                   f"{(str(exc).splitlines() or [''])[0][:200]}); the run directory still holds every "
                   f"result. Set tracking.enabled=false to silence this.")
            log.warning(msg)
            if not _logs_to_stderr():
                print(f"[acopfbench] {msg}", file=sys.stderr)
            _WARNED = True
        _UNREACHABLE.add(self.uri)
        self.enabled = False

    def _connect(self, artifact_location):
        try:
            from mlflow.tracking import MlflowClient
            # the store's creation and migration messages are not the run's news (set after mlflow's
            # import, which configures its loggers afresh)
            logging.getLogger("alembic").setLevel(logging.WARNING)
            logging.getLogger("mlflow.store.db.utils").setLevel(logging.WARNING)
            if self.uri.startswith(("http://", "https://")):
                import requests  # one quick probe instead of MLflow's minutes of HTTP retries
                requests.get(self.uri.rstrip("/") + "/health", timeout=5).raise_for_status()
            with _store_lock(self.uri):
                self.client = MlflowClient(tracking_uri=self.uri)
                exp = _retry(self.client.get_experiment_by_name, self.experiment_name)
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

    def log_params(self, params: dict) -> None:
        if self.enabled and self.run_id:
            try:
                self._batch(params=params)
            except Exception as exc:
                self._off(exc)

    def log_metrics(self, metrics: dict, step: int = 0) -> None:
        if self.enabled and self.run_id:
            vals = [(k, float("nan") if v is None else float(v), step) for k, v in metrics.items()
                    if v is None or isinstance(v, (int, float))]
            try:
                self._batch(metrics=vals)
            except Exception as exc:
                self._off(exc)

    def log_curves(self, curves) -> None:
        if not (self.enabled and self.run_id) or curves is None or not len(curves):
            return
        vals = []
        for r in curves.itertuples():
            vals.append((f"curve.{r.model}.train_loss", r.train_loss, int(r.epoch)))
            if r.val_loss == r.val_loss:
                vals.append((f"curve.{r.model}.val_loss", r.val_loss, int(r.epoch)))
        try:
            self._batch(metrics=vals)
        except Exception as exc:
            self._off(exc)

    def sink(self, metrics: dict, step: int | None, ts: int) -> None:
        """Buffer metrics reported now (``progress.emit_metrics``); sent every ``flush_s`` seconds."""
        if not (self.enabled and self.run_id):
            return
        from mlflow.entities import Metric
        self._pending += [Metric(k, v, ts, 0 if step is None else int(step)) for k, v in metrics.items()]
        if time.monotonic() - self._last_flush >= self.flush_s:
            self.flush()

    def flush(self) -> None:
        self._last_flush = time.monotonic()
        if not (self.enabled and self.run_id and self._pending):
            return
        pending, self._pending = self._pending, []
        try:
            self._batch(metrics=pending)
        except Exception as exc:
            self._off(exc)

    def log_artifacts(self, path: str | Path) -> None:
        if self.enabled and self.run_id:
            try:
                _retry(self.client.log_artifacts, self.run_id, str(path))
            except Exception as exc:
                self._off(exc)

    def set_tag(self, key: str, value) -> None:
        if self.enabled and self.run_id:
            try:
                _retry(self.client.set_tag, self.run_id, key, str(value))
            except Exception as exc:
                self._off(exc)

    def log_artifacts_to(self, path: str | Path, artifact_path: str) -> None:
        """The files under ``path`` as artifacts in the folder ``artifact_path`` of the run."""
        if self.enabled and self.run_id:
            try:
                _retry(self.client.log_artifacts, self.run_id, str(path), artifact_path)
            except Exception as exc:
                self._off(exc)

    def log_artifact(self, path: str | Path, artifact_path: str | None = None) -> None:
        if self.enabled and self.run_id:
            try:
                _retry(self.client.log_artifact, self.run_id, str(path), artifact_path)
            except Exception as exc:
                self._off(exc)

    def end(self, status: str = "FINISHED") -> None:
        self.flush()
        if self.enabled and self.run_id:
            try:
                _retry(self.client.set_terminated, self.run_id, status=status)
            except Exception as exc:
                self._off(exc)


def source_tags(entry: str = "acopfbench") -> dict:
    """MLflow's standard tags of a run started by the command ``entry``: user, source name and type,
    git commit (the package's checkout; absent for an installed wheel), plus the dirty flag."""
    try:
        user = getpass.getuser()
    except Exception:  # no user name in a container without passwd entry
        user = str(os.getuid())
    tags = {"mlflow.user": user, "mlflow.source.name": entry, "mlflow.source.type": "LOCAL",
            "acopfbench.version": __version__}
    commit = git_commit()
    if commit != "unknown":
        tags["mlflow.source.git.commit"] = commit
        tags["git_commit"] = commit
        branch = _git("rev-parse", "--abbrev-ref", "HEAD")
        if branch:
            tags["mlflow.source.git.branch"] = branch
        tags["acopfbench.git_dirty"] = str(git_dirty()).lower()
    return tags


def standard_tags(cfg, net_name: str | None = None) -> dict:
    return {**source_tags(), "case": str(cfg.case), "method": str(cfg.method.name),
            "local_frac": str(cfg.local_frac), **({"network": net_name} if net_name else {})}


@functools.lru_cache(maxsize=1)
def ipopt_version() -> dict:
    """IPOPT's and MUMPS's versions as IPOPT reports them in its banner ("This is Ipopt version
    3.14.19, running with linear solver MUMPS 5.8.2."), from a one-variable solve in a subprocess."""
    code = ("import casadi as ca\n"
            "x = ca.SX.sym('x')\n"
            "s = ca.nlpsol('s', 'ipopt', {'x': x, 'f': x**2}, {'ipopt.print_level': 5, 'ipopt.sb': 'yes',"
            " 'print_time': False, 'ipopt.max_iter': 0})\n"
            "s(x0=1)\n")
    try:
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                             env={**os.environ, "OMP_NUM_THREADS": "1"}).stdout
    except (OSError, subprocess.SubprocessError):
        return {}
    import re
    m = re.search(r"Ipopt version (\S+?),? running with linear solver (\w+) ?([\d.]*)", out)
    if not m:
        return {}
    res = {"ipopt": m.group(1).rstrip(".,")}
    if m.group(2):
        res["linear_solver"] = m.group(2) + (f" {m.group(3).rstrip('.')}" if m.group(3) else "")
    return res


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def environment() -> dict:
    """The run's software and hardware, as ``env.*`` params: python and package versions, IPOPT
    and its linear solver (MUMPS), CPU model, logical cores, the cores this process may use, the
    thread settings (OMP/MKL/OpenBLAS variables, torch's intra-op threads), host and platform."""
    from importlib.metadata import PackageNotFoundError, version
    env = {"env.python": platform.python_version(), "env.platform": platform.platform(),
           "env.host": platform.node(), "env.cpu": _cpu_model(), "env.cpu_count": os.cpu_count()}
    try:
        env["env.cpu_affinity"] = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        pass
    for pkg in ("acopfbench", "numpy", "scipy", "pandas", "torch", "casadi", "mlflow", "hydra-core", "omegaconf",
                "joblib", "pyarrow"):
        try:
            env[f"env.{pkg}"] = version(pkg)
        except PackageNotFoundError:
            pass
    for k, v in ipopt_version().items():
        env[f"env.{k}"] = v
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        env[f"env.{var}"] = os.environ.get(var, "unset")
    if "torch" in sys.modules:
        env["env.torch_threads"] = sys.modules["torch"].get_num_threads()
    return env


try:
    from hydra.experimental.callback import Callback
except ImportError:  # pragma: no cover
    Callback = object


class SweepCallback(Callback):
    """Hydra callback: one MLflow parent run per multirun sweep, terminated when the sweep ends
    (with the sweep's summary table, ``summary.csv``, as its artifact); an interrupted sweep
    (SIGINT, SIGTERM) ends it as KILLED, with any child run left RUNNING."""

    def on_multirun_start(self, config, **kwargs) -> None:
        install_signal_handlers()
        tr = config.get("tracking")
        if tr is None or not tr.enabled:
            return
        sweep_dir = Path(config.hydra.sweep.dir)
        sweep_dir.mkdir(parents=True, exist_ok=True)
        t = Tracker(True, tr.uri, tr.experiment, tr.get("artifact_location"))
        rid = t.start(run_name=f"sweep {sweep_dir.name}", tags={**source_tags(),
                                                                "acopfbench.sweep_dir": str(sweep_dir.resolve()),
                                                                "acopfbench.kind": "sweep",
                                                                "launcher": _launcher_name(config)})
        if rid:
            overrides = list(config.hydra.overrides.task)
            t.log_params({"overrides": " ".join(overrides), **environment()})
            (sweep_dir / PARENT_FILE).write_text(rid)
            _open_sweep(t, sweep_dir)

    def on_multirun_end(self, config, **kwargs) -> None:
        sweep_dir = Path(config.hydra.sweep.dir)
        table = None
        try:
            table = write_summary(sweep_dir)
        except Exception:  # the summary must not turn a finished sweep into a failed one
            log.warning("could not write the sweep's summary", exc_info=True)
        tr = config.get("tracking")
        f = sweep_dir / PARENT_FILE
        if tr is None or not tr.enabled or not f.exists():
            return
        t = Tracker(True, tr.uri, tr.experiment)
        t.run_id = f.read_text().strip()
        if t.enabled:
            try:
                children = t.client.search_runs([t.experiment_id], f"tags.mlflow.parentRunId = '{t.run_id}'")
                failed = sum(r.info.status == "FAILED" for r in children)
                t.log_metrics({"jobs": len(children), "jobs_failed": failed})
            except Exception:
                pass
            if table is not None:
                t.log_artifact(sweep_dir / SUMMARY_FILE)
            for name in ("multirun.yaml",):
                if (sweep_dir / name).exists():
                    t.log_artifact(sweep_dir / name)
        t.end("FINISHED")
        _OPEN_SWEEPS.pop(t.run_id, None)


def _launcher_name(config) -> str:
    try:
        return str(config.hydra.launcher._target_).rsplit(".", 1)[-1]
    except Exception:
        return "?"


# sweeps whose parent run this process opened and has not ended: run id -> (tracker, sweep dir)
_OPEN_SWEEPS: dict[str, tuple] = {}


def _open_sweep(t: Tracker, sweep_dir: Path) -> None:
    if not _OPEN_SWEEPS:
        atexit.register(close_open_sweep, "FAILED")
    _OPEN_SWEEPS[t.run_id] = (t, sweep_dir)


def close_open_sweep(status: str = "KILLED") -> None:
    """End every sweep parent run this process opened and did not end (an interrupted or crashed
    sweep) with ``status``, and its child runs still RUNNING (jobs stopped with it) as KILLED;
    the summary of the jobs that did finish is written and logged first."""
    while _OPEN_SWEEPS:
        rid, (t, sweep_dir) = _OPEN_SWEEPS.popitem()
        try:
            if write_summary(sweep_dir) is not None:
                t.log_artifact(sweep_dir / SUMMARY_FILE)
        except Exception:
            log.debug("summary of an interrupted sweep failed", exc_info=True)
        if t.enabled:
            try:
                for r in t.client.search_runs([t.experiment_id], f"tags.mlflow.parentRunId = '{rid}' "
                                                                 f"and attributes.status = 'RUNNING'"):
                    _retry(t.client.set_terminated, r.info.run_id, status="KILLED")
            except Exception:
                log.debug("could not end the children of sweep %s", rid, exc_info=True)
        t.end(status)
        log.warning("sweep %s ended as %s", sweep_dir, status)


SUMMARY_COLUMNS = ["job", "case", "method", "local_frac", "seed", "cost_ratio_mean", "global_rate",
                   "ipopt_time_median_s", "status", "run_dir"]


def sweep_summary(sweep_dir: str | Path):
    """One row per job directory of a sweep (job, case, method, local_frac, seed, cost ratio,
    global rate, IPOPT median time, status), from each job's saved ``.hydra/config.yaml`` and
    ``metrics.json``: status FINISHED (metrics written), FAILED (``error.txt``), KILLED
    (``interrupted.txt``) or RUNNING (none of them: not finished)."""
    import pandas as pd
    from omegaconf import OmegaConf
    rows = []
    for d in sorted(Path(sweep_dir).iterdir(), key=lambda p: (len(p.name), p.name)):
        cfg_file = d / ".hydra" / "config.yaml"
        if not d.is_dir() or not cfg_file.exists():
            continue
        cfg = OmegaConf.load(cfg_file)
        m = json.loads((d / "metrics.json").read_text()) if (d / "metrics.json").exists() else {}
        status = ("FINISHED" if m else "FAILED" if (d / "error.txt").exists()
                  else "KILLED" if (d / "interrupted.txt").exists() else "RUNNING")
        rows.append({"job": d.name, "case": str(cfg.get("case")), "method": str(OmegaConf.select(cfg, "method.name")),
                     "local_frac": cfg.get("local_frac"), "seed": cfg.get("seed"),
                     "cost_ratio_mean": m.get("cost_ratio_mean"), "global_rate": m.get("global_rate"),
                     "ipopt_time_median_s": m.get("ipopt_time_median_s"), "status": status, "run_dir": str(d)})
    return pd.DataFrame(rows, columns=SUMMARY_COLUMNS)


def format_summary(df) -> str:
    """The summary as a fixed-width text table (numbers to 4 significant digits)."""
    if not len(df):
        return "(no jobs)"
    shown = df.drop(columns=["run_dir"]).copy()
    for c in ("cost_ratio_mean", "global_rate", "ipopt_time_median_s"):
        shown[c] = [("-" if v is None or v != v else f"{float(v):.4g}") for v in shown[c]]
    return shown.to_string(index=False)


def write_summary(sweep_dir: str | Path):
    """Write ``summary.csv`` into the sweep directory and print the table (the multirun's last
    output); returns the table, or None when the sweep has no job directories."""
    sweep_dir = Path(sweep_dir)
    if not sweep_dir.is_dir():
        return None
    df = sweep_summary(sweep_dir)
    if not len(df):
        return None
    df.to_csv(sweep_dir / SUMMARY_FILE, index=False)
    n_ok = int((df.status == "FINISHED").sum())
    text = format_summary(df)
    log.debug("sweep summary (%d of %d jobs finished), %s:\n%s", n_ok, len(df), sweep_dir / SUMMARY_FILE, text)
    print(f"\nsweep {sweep_dir}: {n_ok} of {len(df)} jobs finished\n{text}\n(table: {sweep_dir / SUMMARY_FILE})",
          flush=True)
    return df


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
