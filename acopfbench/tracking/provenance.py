"""Provenance of a run: the package's git checkout, MLflow's standard source tags, and the
environment (package versions, IPOPT and MUMPS, CPU, cores, thread settings) logged as ``env.*``
params."""

from __future__ import annotations

import getpass
import os
import platform
import re
import subprocess
import sys
from pathlib import Path

from acopfbench.core.threads import THREAD_VARS
from acopfbench.core.versions import __version__, ipopt_version


#: A git commit id as a run records it: 7 to 40 hexadecimal digits (an abbreviated or full SHA-1)
COMMIT_RE = re.compile(r"[0-9a-fA-F]{7,40}")


def valid_commit(value) -> str | None:
    """``value`` where it is a git commit id (:data:`COMMIT_RE`), else None: a value read from a
    store, a dataset or a file is passed to git only after this check (so that a tag reading
    ``--output=<file>`` never reaches git as an option)."""
    text = str(value or "").strip()
    return text if COMMIT_RE.fullmatch(text) else None


def _git(*args: str) -> str | None:
    """``git <args>`` in the package's own folder (its source checkout); None outside one."""
    try:
        out = subprocess.run(["git", *args], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent)
        return out.stdout.strip() if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def git_commit() -> str:
    """The package checkout's HEAD commit, or ``'unknown'`` (no checkout, or not a commit id)."""
    return valid_commit(_git("rev-parse", "--verify", "HEAD")) or "unknown"


def git_dirty() -> bool | None:
    """Whether the package's checkout has uncommitted changes to tracked files (None: not a
    checkout, e.g. an installed wheel)."""
    out = _git("status", "--porcelain", "--untracked-files=no")
    return None if out is None else bool(out)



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


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``), else what :mod:`platform` knows."""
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
           "env.host": platform.node(), "env.cpu": cpu_model(), "env.cpu_count": os.cpu_count()}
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
    for var in THREAD_VARS:
        env[f"env.{var}"] = os.environ.get(var, "unset")
    if "torch" in sys.modules:
        env["env.torch_threads"] = sys.modules["torch"].get_num_threads()
    return env
