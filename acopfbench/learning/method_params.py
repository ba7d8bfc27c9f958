"""The ``method.*`` settings each method reads, with their checks (no torch import: the settings pass
runs them before anything heavy is loaded).  Each method class takes its entry as its
``params_checks`` (:meth:`acopfbench.learning.methods.base.Method.check_params`)."""

from __future__ import annotations

from collections.abc import Mapping
from functools import partial

from acopfbench.core import checks
from acopfbench.core.errors import ConfigError

#: The Lagrangian variants (:data:`acopfbench.opf.lagrangian.VARIANTS`; a test holds them equal).
VARIANTS = ("faithful", "box", "diffbound", "adaptive")
#: ``method.start_options`` of ``regression_pd`` (its ``START_PRESETS``; a test holds them equal).
REGRESSION_PD_PRESETS = ("tuned", "warm", "near", "default")

_variant = partial(checks.choice, options=VARIANTS)

#: method name -> {setting: check (key, value) -> None}
PARAMS: dict[str, dict] = {
    "lagrangian": {"variant": _variant},
    "baker2020": {"output_map": partial(checks.choice, options=("labels", "bounds"))},
    "flat": {}, "default": {}, "random": {}, "regression": {},
    "iterative": {"variant": _variant, "max_rounds": partial(checks.integer, lo=1),
                  "rtol": partial(checks.number, lo=0, lo_open=True)},
    "oracle": {"dual": checks.boolean},
    "lagrangian_relabel": {"variant": _variant, "dual": checks.boolean,
                           "start_options": partial(checks.choice, options=("near", "warm", "default"))},
    "regression_pd": {"dual": checks.boolean, "regressor": partial(checks.choice, options=("ridge", "mlp")),
                      "alpha": partial(checks.number, lo=0, lo_open=True),
                      "n_components": partial(checks.integer, lo=1),
                      "start_options": partial(checks.choice, options=REGRESSION_PD_PRESETS)},
    "oracle_label": {"dual": checks.boolean},
}


class UnknownMethodError(ConfigError):
    pass


def method_checks(name) -> dict:
    """The settings checks of method ``name`` (:class:`UnknownMethodError` for no such method)."""
    if name not in PARAMS:
        raise UnknownMethodError(f"method.name={name!r}: unknown method; valid: {', '.join(sorted(PARAMS))}"
                                 f"{checks.nearest_hint(str(name), PARAMS)}")
    return PARAMS[name]


def check_params(name: str, params: Mapping, key: str = "method") -> None:
    """Refuse, before any work, a ``method.*`` setting that method ``name`` does not read or a value
    its check refuses (:class:`ConfigError` naming the key); unset (None) settings are skipped."""
    known = method_checks(name)
    for k, v in params.items():
        if k == "name" or v is None:
            continue
        if k not in known:
            raise ConfigError(f"{key}.{k}={v!r}: not a setting of method={name} "
                              f"(its settings: {', '.join(sorted(known)) or 'none'})")
        known[k](f"{key}.{k}", v)


def check_method(params: Mapping) -> None:
    """Refuse a ``method`` group no method can run: an unknown ``method.name``, a setting the
    method does not read, or a bad value."""
    check_params(params.get("name"), params)
