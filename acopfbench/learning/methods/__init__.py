"""The methods, one file each, and their registry (name -> class)."""

from __future__ import annotations

from acopfbench.learning.method_params import UnknownMethodError, check_method, method_checks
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


def get_method(name: str) -> type[Method]:
    method_checks(name)  # UnknownMethodError naming the valid ones
    return METHODS[name]


__all__ = ["METHODS", "Context", "InstanceRecord", "Method", "Prediction", "get_method", "check_method", "UnknownMethodError"]
