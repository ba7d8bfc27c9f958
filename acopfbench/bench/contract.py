"""The harness's side of the method contract (``docs/METHOD_CONTRACT.md``): what it checks of a
method and what it keeps from it.

* every call into a method (``fit``, ``predict``, ``solve_instance``) runs under :func:`calling`: an
  exception the method raises ends the run as one :class:`~acopfbench.core.errors.MethodError`
  naming the method (and a plugin's package and version), the original traceback chained to it;
  an :class:`~acopfbench.core.errors.InputError` (a setting the method refuses) passes unchanged;
  so do ``SystemExit`` (``sys.exit(0)`` included: a method may not end the process) and a
  ``KeyboardInterrupt`` raised while no SIGINT or SIGTERM was received, each a method failure; a
  real signal (:func:`acopfbench.core.progress.signal_received`) passes as
  :class:`~acopfbench.core.progress.Interrupted`, and the run ends KILLED;
* ``fit`` and ``predict`` together may take at most ``method.timeout_s`` seconds (:class:`TimeLimit`:
  SIGALRM in the main thread raises inside the method's Python code; past it, a
  :class:`~acopfbench.core.errors.MethodTimeoutError`).  A hang inside C code that never returns
  to Python (a solver's own loop) is stopped only when it returns;
* ``predict`` sees only the test loads (:data:`INPUT_COLUMNS`), never their labels, and may not call
  IPOPT (:func:`no_ipopt`); an oracle (``Method.oracle = True``) is exempt from both;
* its :class:`~acopfbench.learning.methods.base.Prediction` is checked before any test load is solved
  (:func:`check_prediction`): one start per test load, each ``None`` (no start: solved from flat,
  counted as a fallback) or a :class:`~acopfbench.opf.start.Start` of the problem's dimensions
  without NaN or inf; anything else is a :class:`~acopfbench.core.errors.MethodContractError`;
* a method's parameters are checked against its class's ``param_defaults`` and ``param_checks``
  where it declares them (:func:`method_params`; a built-in's again, the settings pass checked them).
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
import time

import numpy as np
import pandas as pd

from acopfbench.core.errors import ConfigError, InputError, MethodContractError, MethodError, MethodTimeoutError
from acopfbench.core.progress import Interrupted, signal_received, signals_handled
from acopfbench.opf.nlp import NLPBase
from acopfbench.opf.start import Start
from acopfbench.learning.methods import Prediction, method_origin

#: the columns of a test row a method's ``predict`` and final step see (the loads, no label; where the
#: dataset's topology varies, also the row's outage: ``br_out``, ``gen_out``, -1 for none)
INPUT_COLUMNS = ("sample", "pd", "qd", "br_out", "gen_out")


def describe(name: str) -> str:
    """``'<name>'``, with ``(plugin <package> <version>)`` for a plugin's method."""
    pkg, ver = method_origin(name)
    return f"'{name}'" if pkg == "acopfbench" else f"'{name}' (plugin {pkg} {ver})"


def one_line(text: str, limit: int = 300) -> str:
    s = " ".join(str(text).split())
    return s if len(s) <= limit else s[:limit - 3] + "..."


log = logging.getLogger(__name__)


class _Alarm(BaseException):
    """Raised by :class:`TimeLimit`'s SIGALRM inside a method's code (a BaseException, so that a
    method's own ``except Exception`` does not swallow it)."""


class TimeLimit:
    """The time a method's calls may take together (``method.timeout_s``; None: no limit): each
    call made under :meth:`armed` runs with a one-shot SIGALRM timer set to what is left, whose
    handler raises :class:`_Alarm` inside the method's Python code.  Enforced in the main thread
    only (signals are delivered there; elsewhere the limit is logged as not enforced); the
    previous SIGALRM handler and timer are restored after each call.  A call stuck in C code that
    does not return to Python is stopped only when it returns."""

    def __init__(self, name: str, seconds: float | None):
        self.name = name
        self.seconds = None if seconds is None else float(seconds)
        self.used = 0.0
        self.fired = False  # the limit was reached (even where the method turned the alarm into another error)
        self._armed = False
        self._saved = None

    def _on_alarm(self, signum, frame):
        if self._armed:  # one shot: a late delivery after the call returned does nothing
            self._armed = False
            self.fired = True
            raise _Alarm()

    @contextlib.contextmanager
    def armed(self):
        if self.seconds is None:
            yield
            return
        if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "setitimer"):
            log.warning("method.timeout_s=%g is not enforced for method %s: not in the main thread", self.seconds,
                        self.name)
            yield
            return
        left = max(1e-3, self.seconds - self.used)
        self._saved = (signal.signal(signal.SIGALRM, self._on_alarm), signal.setitimer(signal.ITIMER_REAL, 0),
                       time.perf_counter())
        self._armed = True
        signal.setitimer(signal.ITIMER_REAL, left)
        try:
            yield
        finally:
            self.release()

    def release(self) -> None:
        """Stop the timer and restore SIGALRM's previous handler and timer (idempotent)."""
        self._armed = False
        if self._saved is None:
            return
        signal.setitimer(signal.ITIMER_REAL, 0)
        handler, (delay, interval), t0 = self._saved
        self._saved = None
        elapsed = time.perf_counter() - t0
        self.used += elapsed
        signal.signal(signal.SIGALRM, handler)
        if delay > 0:  # someone else's timer, running before the call: what is left of it
            signal.setitimer(signal.ITIMER_REAL, max(1e-3, delay - elapsed), interval)


def _exit_text(exc: BaseException) -> str:
    if isinstance(exc, SystemExit):
        call = "sys.exit()" if exc.code is None else f"sys.exit({exc.code!r})"
        return f"it called {call} (SystemExit); a method must raise an exception, not end the process"
    if isinstance(exc, KeyboardInterrupt):
        return "it raised KeyboardInterrupt, though no SIGINT or SIGTERM was received"
    return f"{type(exc).__name__}: {one_line(exc)}"


def calling(name: str, stage: str, fn, *args, limit: TimeLimit | None = None):
    """``fn(*args)``, the method ``name``'s ``stage`` (within ``limit``, a :class:`TimeLimit`);
    its exception, ``SystemExit`` and a KeyboardInterrupt that no signal caused included, as one
    :class:`MethodError` (module docstring); a real signal as
    :class:`~acopfbench.core.progress.Interrupted`."""
    try:
        with limit.armed() if limit is not None else contextlib.nullcontext():
            return fn(*args)
    except BaseException as exc:
        if limit is not None:
            limit.release()
        if limit is not None and (limit.fired or isinstance(exc, _Alarm)) and signal_received() is None:
            raise MethodTimeoutError(f"method {describe(name)} exceeded method.timeout_s={limit.seconds:g} s in "
                                     f"{stage} (the limit on fit and predict together)") from exc
        _method_failure(name, stage, exc)


def _method_failure(name: str, stage: str, exc: BaseException):
    """Raise what ``exc``, escaping the method's ``stage``, means for the run (:func:`calling`)."""
    if isinstance(exc, InputError):
        raise exc
    if isinstance(exc, Exception):
        raise MethodError(f"method {describe(name)} failed in {stage}: {type(exc).__name__}: "
                          f"{one_line(exc)}") from exc
    else:  # SystemExit, KeyboardInterrupt, ...: the method's, unless a signal came
        signum = exc.signum if isinstance(exc, Interrupted) else signal_received()
        if signum is not None:
            if isinstance(exc, Interrupted):
                raise exc
            raise Interrupted(signum) from exc
        if isinstance(exc, KeyboardInterrupt) and not signals_handled():
            raise exc  # Python's own SIGINT handler: a Ctrl-C cannot be told from the method's own
        raise MethodError(f"method {describe(name)} failed in {stage}: {_exit_text(exc)}") from exc


def inputs_only(test: pd.DataFrame) -> pd.DataFrame:
    """The test loads without their labels (:data:`INPUT_COLUMNS`)."""
    return test[[c for c in INPUT_COLUMNS if c in test.columns]].copy()


@contextlib.contextmanager
def no_ipopt(name: str, stage: str):
    """Inside: any IPOPT solve (ACOPF, partial Lagrangian) is refused as a contract breach."""
    def refuse(self, *a, **k):
        raise MethodContractError(f"method {describe(name)} broke the contract in {stage}: it called IPOPT "
                                  f"({type(self).__name__}) on a test load; a method's solves of test loads "
                                  "belong in its final step (solve_instance), where they are timed")
    saved = NLPBase.run
    NLPBase.run = refuse
    try:
        yield
    finally:
        NLPBase.run = saved


def _breach(name: str, what: str) -> MethodContractError:
    return MethodContractError(f"method {describe(name)} broke the contract: {what}")


def _check_vector(name: str, i: int, label: str, v, n: int) -> None:
    a = np.asarray(v, float).ravel() if v is not None else None
    if a is None:
        return
    if a.shape != (n,):
        raise _breach(name, f"the start of test load {i} has {label} of {a.size} entries, expected {n}")
    if not np.all(np.isfinite(a)):
        bad = np.flatnonzero(~np.isfinite(a))[:5].tolist()
        raise _breach(name, f"the start of test load {i} has NaN or inf in {label} (positions {bad})")


def check_prediction(name: str, pred, n_test: int, nlp) -> None:
    """Refuse a prediction that breaks the contract (module docstring), naming the first fault."""
    if not isinstance(pred, Prediction):
        raise _breach(name, f"predict returned {type(pred).__name__}, expected a Prediction")
    starts = pred.starts
    if not isinstance(starts, (list, tuple)) or len(starts) != n_test:
        got = len(starts) if hasattr(starts, "__len__") else type(starts).__name__
        raise _breach(name, f"predict returned {got} starts for {n_test} test loads (one per load: a Start or None)")
    t = pred.inference_time_s
    if not (isinstance(t, (int, float, np.floating)) and np.isfinite(t) and t >= 0):
        raise _breach(name, f"inference_time_s={t!r}, expected a finite number of seconds >= 0")
    ng = nlp.ng_constraints
    for i, st in enumerate(starts):
        if st is None:
            continue
        if not isinstance(st, Start):
            raise _breach(name, f"the start of test load {i} is {type(st).__name__}, expected a Start or None")
        _check_vector(name, i, "x0", st.x0, nlp.nx)
        _check_vector(name, i, "lam_x0", st.lam_x0, nlp.nx)
        _check_vector(name, i, "lam_g0", st.lam_g0, ng)
        if not isinstance(st.options, dict):
            raise _breach(name, f"the start of test load {i} has options {st.options!r}, expected a dict")


def method_params(cls, name: str, method_cfg: dict) -> dict:
    """The parameters a method is built with (:meth:`~acopfbench.learning.methods.base.Method.resolve_params`):
    its ``param_defaults`` where declared, then the keys of its ``method`` config (``name``,
    ``timeout_s`` and ``params`` aside) and the ``params`` mapping.  Where the class declares
    ``param_defaults``, a key of ``params`` it does not declare is refused, and so is any other
    parameter or value its :meth:`~acopfbench.learning.methods.base.Method.check_params` refuses."""
    own = dict(method_cfg.get("params") or {})
    defaults = getattr(cls, "param_defaults", None)
    if defaults is not None:
        bad = sorted(set(own) - set(defaults))
        if bad:
            valid = ", ".join(sorted(defaults)) or "none"
            raise ConfigError(f"method.params.{bad[0]}: method {describe(name)} has no parameter "
                              f"{bad[0]!r}; its parameters: {valid}")
    cls.check_params(method_cfg)
    return cls.resolve_params(method_cfg)
