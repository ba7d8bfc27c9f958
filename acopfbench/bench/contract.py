"""The harness's side of the method contract (``docs/METHOD_CONTRACT.md``): what it checks of a
method and what it keeps from it.

* every call into a method (``fit``, ``predict``, ``solve_instance``) runs under :func:`calling`: an
  exception the method raises ends the run as one :class:`~acopfbench.core.errors.MethodError`
  naming the method (and a plugin's package and version), the original traceback chained to it;
  an :class:`~acopfbench.core.errors.InputError` (a setting the method refuses) passes unchanged;
* ``predict`` sees only the test loads (:data:`INPUT_COLUMNS`), never their labels, and may not call
  IPOPT (:func:`no_ipopt`); an oracle (``Method.oracle = True``) is exempt from both;
* its :class:`~acopfbench.learning.methods.base.Prediction` is checked before any test load is solved
  (:func:`check_prediction`): one start per test load, each ``None`` (no start: solved from flat,
  counted as a fallback) or a :class:`~acopfbench.opf.start.Start` of the problem's dimensions
  without NaN or inf; anything else is a :class:`~acopfbench.core.errors.MethodContractError`;
* a plugin's own parameters (``method.params``) are checked against its ``param_defaults`` where it
  declares them (:func:`method_params`).
"""

from __future__ import annotations

import contextlib

import numpy as np
import pandas as pd

from acopfbench.core.errors import ConfigError, InputError, MethodContractError, MethodError
from acopfbench.opf.nlp import NLPBase
from acopfbench.opf.start import Start
from acopfbench.learning.methods import Prediction, method_origin

#: the columns of a test row a method's ``predict`` and final step see (the loads, no label)
INPUT_COLUMNS = ("sample", "pd", "qd")


def describe(name: str) -> str:
    """``'<name>'``, with ``(plugin <package> <version>)`` for a plugin's method."""
    pkg, ver = method_origin(name)
    return f"'{name}'" if pkg == "acopfbench" else f"'{name}' (plugin {pkg} {ver})"


def one_line(text: str, limit: int = 300) -> str:
    s = " ".join(str(text).split())
    return s if len(s) <= limit else s[:limit - 3] + "..."


def calling(name: str, stage: str, fn, *args):
    """``fn(*args)``, the method ``name``'s ``stage``; its exception as one :class:`MethodError`."""
    try:
        return fn(*args)
    except InputError:
        raise
    except Exception as exc:
        raise MethodError(f"method {describe(name)} failed in {stage}: {type(exc).__name__}: "
                          f"{one_line(exc)}") from exc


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
    """The parameters a method is built with: the set fields of its ``method`` config (``name``
    and ``params`` aside) and the ``params`` mapping; where the class declares
    ``param_defaults``, those fill what is not given and any other key of ``params`` is refused."""
    cfg = dict(method_cfg)
    own = dict(cfg.pop("params", None) or {})
    cfg.pop("name", None)
    params = {k: v for k, v in cfg.items() if v is not None}
    defaults = getattr(cls, "param_defaults", None)
    if defaults is not None:
        bad = sorted(set(own) - set(defaults))
        if bad:
            valid = ", ".join(sorted(defaults)) or "none"
            raise ConfigError(f"method.params.{bad[0]}: method {describe(name)} has no parameter "
                              f"{bad[0]!r}; its parameters: {valid}")
        own = {**defaults, **own}
    return {**params, **own}
