"""The methods, one file each, and their registry (name -> class): the built-in :data:`METHODS`
and the methods installed by other packages through the entry-point group ``acopfbench.methods``
(:mod:`acopfbench.core.plugins`; the contract: ``docs/METHOD_CONTRACT.md``)."""

from __future__ import annotations

from acopfbench import __version__
from acopfbench.core.errors import InputError
from acopfbench.core.plugins import plugin_methods
from acopfbench.learning.method_params import (UnknownMethodError, check_method, known_methods,  # noqa: F401  (re-exported)
                                              unknown_method_message)
from acopfbench.learning.methods.baker2020 import Baker2020
from acopfbench.learning.methods.base import Context, InstanceRecord, Method, Prediction
from acopfbench.learning.methods.label_free import LabelFree
from acopfbench.learning.methods.lagrangian import LagrangianMethod
from acopfbench.learning.methods.lagrangian_relabel import LagrangianRelabel
from acopfbench.learning.methods.oracle_label import LabelOracle
from acopfbench.learning.methods.regression_pd import RegressionPD
from acopfbench.learning.methods.baselines import DefaultStart, FlatStart, IterativeMethod, OracleStart, RandomStart, RegressionStart

METHODS: dict[str, type[Method]] = {
    "lagrangian": LagrangianMethod,
    "baker2020": Baker2020,
    "flat": FlatStart,
    "default": DefaultStart,
    "random": RandomStart,
    "regression": RegressionStart,
    "iterative": IterativeMethod,
    "oracle": OracleStart,
    "lagrangian_relabel": LagrangianRelabel,
    "regression_pd": RegressionPD,
    "oracle_label": LabelOracle,
    "label_free": LabelFree,
}


class PluginLoadError(InputError):
    """An installed plugin's method class that cannot be imported or is no :class:`Method`."""


def get_method(name: str) -> type[Method]:
    """The class of method ``name``: built-in, else the installed plugin's (imported now)."""
    if name in METHODS:
        return METHODS[name]
    p = plugin_methods().get(name)
    if p is None:
        raise UnknownMethodError(unknown_method_message(name))
    from importlib.metadata import EntryPoint
    try:
        cls = EntryPoint(name=p.name, value=p.value, group="acopfbench.methods").load()
    except Exception as exc:
        raise PluginLoadError(f"method {p.describe()}: cannot import {p.value}: {type(exc).__name__}: {exc}") from exc
    if not (isinstance(cls, type) and issubclass(cls, Method)):
        raise PluginLoadError(f"method {p.describe()}: {p.value} is {cls!r}, not a subclass of "
                              "acopfbench.learning.methods.base.Method")
    return cls


def method_origin(name: str) -> tuple[str, str]:
    """(package, version) that provides method ``name``: ``acopfbench`` and its version for a
    built-in, the plugin's distribution for a plugin's; ``("?", "?")`` for an unknown name."""
    if name in METHODS:
        return "acopfbench", __version__
    p = plugin_methods().get(name)
    return (p.package, p.version) if p is not None else ("?", "?")


__all__ = ["METHODS", "Context", "InstanceRecord", "Method", "Prediction", "PluginLoadError", "UnknownMethodError",
           "check_method", "get_method", "known_methods", "method_origin", "unknown_method_message"]
