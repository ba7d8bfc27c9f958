"""The methods, one file each, and their registry (name -> class)."""

from __future__ import annotations

from acopfbench.core.checks import nearest_hint
from acopfbench.core.errors import ConfigError
from acopfbench.learning.methods.baker2020 import Baker2020
from acopfbench.learning.methods.base import Context, InstanceRecord, Method, Prediction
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
}


class UnknownMethodError(ConfigError):
    pass


def get_method(name: str) -> type[Method]:
    if name not in METHODS:
        raise UnknownMethodError(f"method.name={name!r}: unknown method; valid: {', '.join(sorted(METHODS))}"
                                 f"{nearest_hint(str(name), METHODS)}")
    return METHODS[name]


def check_method(params) -> None:
    """Refuse, before any work, a ``method`` group no method can run: an unknown ``method.name``, a
    setting the method does not read, or a bad value (:meth:`Method.check_params`)."""
    get_method(params.get("name")).check_params(params)


__all__ = ["METHODS", "Context", "InstanceRecord", "Method", "Prediction", "get_method", "check_method", "UnknownMethodError"]
