"""IPOPT options checked against the IPOPT that CasADi bundles, before any long work.

:func:`check_ipopt_options` sets the options on a one-variable NLP (``min x^2``) and solves it
once: CasADi refuses an option name IPOPT does not register and a value of the wrong type, IPOPT
refuses a value outside its range or its list of settings, and an option that IPOPT accepts but
cannot act on (a linear solver that is not there) ends that solve with ``Invalid_Option``.  Each is
turned into a :class:`~acopfbench.core.errors.ConfigError` naming the option, its value and what
IPOPT expects; for a name, the nearest of IPOPT's own documented options
(:func:`known_options`, read from ``print_options_documentation``) is suggested.  IPOPT writes
its complaints to the C-level stdout: they are captured (:func:`_captured_output`), never shown.
"""

from __future__ import annotations

import contextlib
import functools
import io
import os
import re
import sys
import tempfile

from acopfbench.core.checks import nearest_hint
from acopfbench.core.errors import ConfigError

#: The key the options are given under in a run's configuration.
KEY = "solver.ipopt"


@contextlib.contextmanager
def _captured_output():
    """Capture what IPOPT prints: CasADi sends it to Python's ``sys.stdout`` (where CasADi's output
    is redirected) or the C-level file descriptors 1 and 2; yields a callable that returns the text."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    py = io.StringIO()
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 1)
        os.dup2(tmp.fileno(), 2)
        text: list[str] = []
        try:
            with contextlib.redirect_stdout(py), contextlib.redirect_stderr(py):
                yield lambda: "".join(text)
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
            tmp.seek(0)
            text.append(tmp.read().decode("utf-8", "replace") + py.getvalue())


def _try(options: dict, print_level: int = 0) -> tuple[str, str]:
    """Solve ``min x^2`` with IPOPT ``options``: (CasADi's error, or ``status:<IPOPT's return
    status>`` when it ran; IPOPT's captured output at ``print_level`` unless ``options`` set one)."""
    import casadi as ca
    x = ca.SX.sym("x")
    opts = {"print_level": print_level, "sb": "yes", **options}
    with _captured_output() as out:
        try:
            solver = ca.nlpsol("ipopt_option_check", "ipopt", {"x": x, "f": x ** 2},
                               {"ipopt": opts, "print_time": False, "error_on_fail": False})
            solver(x0=1.0)
            result = f"status:{solver.stats().get('return_status')}"
        except RuntimeError as exc:
            result = str(exc)
    return result, out()


@functools.lru_cache(maxsize=1)
def known_options() -> tuple[str, ...]:
    """The names of every option IPOPT documents (``print_options_documentation``, advanced ones
    included), sorted."""
    _, text = _try({"print_options_documentation": "yes", "print_advanced_options": "yes"}, print_level=5)
    return tuple(sorted(set(re.findall(r"^([a-z][a-z0-9_]+) {2,}\S", text, flags=re.M))))


def check_ipopt_options(options: dict) -> None:
    """Refuse an IPOPT option set before any long work (see the module docstring): a
    :class:`ConfigError` naming the first bad option."""
    options = dict(options or {})
    if not options:
        return
    for name, value in options.items():
        if not isinstance(name, str) or isinstance(value, (dict, list, tuple)) or value is None:
            raise ConfigError(f"{KEY}.{name}={value!r}: expected an IPOPT option name with a number or text value")
    result, text = _try(options)
    if result == "status:Invalid_Option" or not result.startswith("status:"):
        _explain(options, result, text)


def _explain(options: dict, result: str, text: str) -> None:
    """Find and name the option that made IPOPT or CasADi refuse ``options``."""
    m = re.search(r"No such IPOPT option: (\w+)", result)
    if m:
        name = m.group(1)
        raise ConfigError(f"{KEY}.{name}={options.get(name)!r}: IPOPT has no option {name!r}"
                          f"{nearest_hint(name, known_options())}; its options: the IPOPT documentation, "
                          f"or `ipopt --print-options` where IPOPT is installed")
    m = re.search(r'Setting: "(.*?)" is not a valid setting for Option: (\w+)', text)
    if m:
        name = m.group(2)
        raise ConfigError(f"{KEY}.{name}={options.get(name, m.group(1))!r}: not a valid setting of IPOPT's "
                          f"option {name}; expected {_expected(text, name)}")
    for name, value in options.items():  # a type mismatch or a setting refused at solve time: try each alone
        alone, alone_text = _try({name: value}, print_level=5)
        if "type mismatch" in alone:
            raise ConfigError(f"{KEY}.{name}={value!r}: the wrong type for IPOPT's option {name} (a number "
                              f"where it takes text, or text where it takes a number)")
        if alone == "status:Invalid_Option" or not alone.startswith("status:"):
            raise ConfigError(f"{KEY}.{name}={value!r}: refused by IPOPT ({alone.replace('status:', 'status ')}): "
                              f"{_why(alone_text) or alone}")
    raise ConfigError(f"{KEY}={options}: refused by IPOPT ({result.replace('status:', 'status ')}): "
                      f"{_why(text) or result}")


def _expected(text: str, name: str) -> str:
    """What IPOPT's documentation block (printed with its complaint) says option ``name`` takes:
    its settings, or its range ``lo < name <= hi`` with IPOPT's default."""
    block = text.split(f"### {name} ", 1)[-1]
    settings = re.findall(r"^\t(\S+) \(", block, flags=re.M)
    if settings:
        return "one of " + ", ".join(settings)
    rng = re.search(r"^(\S+) (<=?) \(\s*(\S+)\) (<=?) (\S+)", block, flags=re.M)
    if rng:
        lo, op_lo, default, op_hi, hi = rng.groups()
        return f"{lo} {op_lo} {name} {op_hi} {hi} (IPOPT's default {default})"
    return "a value in its documented range"


def _why(text: str) -> str:
    """IPOPT's own reason in its output: the exception message, else the EXIT line."""
    for pattern in (r"Exception message: (.+)", r"EXIT: (.+)"):
        m = re.search(pattern, text)
        if m:
            return m.group(1).strip()
    return ""
