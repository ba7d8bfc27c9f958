"""The software a result was computed with: acopfbench's own version (:data:`__version__`, the
one place it is written; ``acopfbench.__version__`` is this), package versions (from their
installed metadata) and IPOPT's own version with its linear solver (from IPOPT's banner, in a
subprocess), recorded with a dataset when it is built (``meta.json``) and with every tracked run
(``env.*`` params)."""

from __future__ import annotations

import functools
import platform
import re
import subprocess
import sys

from acopfbench.core.threads import one_thread_env

#: acopfbench's version as the running code states it (pyproject.toml's ``version``; kept in step by
#: ``tests/test_package.py``), whatever install's metadata is found.
__version__ = "0.1.0"

#: The packages whose versions a dataset records (the labels' solver stack and its file format).
DATASET_PACKAGES = ("acopfbench", "casadi", "clarabel", "numpy", "scipy", "pandas", "pyarrow")


def package_versions(names=DATASET_PACKAGES) -> dict:
    """``{name: version}`` of the installed packages ``names`` (absent ones left out)."""
    from importlib.metadata import PackageNotFoundError, version
    out = {}
    for name in names:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            pass
    return out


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
                             env=one_thread_env()).stdout
    except (OSError, subprocess.SubprocessError):
        return {}
    m = re.search(r"Ipopt version (\S+?),? running with linear solver (\w+) ?([\d.]*)", out)
    if not m:
        return {}
    res = {"ipopt": m.group(1).rstrip(".,")}
    if m.group(2):
        res["linear_solver"] = m.group(2) + (f" {m.group(3).rstrip('.')}" if m.group(3) else "")
    return res


def dataset_software() -> dict:
    """What a dataset records of the software that labels it: Python, :data:`DATASET_PACKAGES`
    (acopfbench's own version as the running code states it, whatever install's metadata is
    found), IPOPT and its linear solver."""
    return {"python": platform.python_version(), **package_versions(), "acopfbench": __version__, **ipopt_version()}
