"""The ``method.*`` settings each method reads, with their checks (no torch import: the settings pass
runs them before anything heavy is loaded).  Each method class takes its entry as its
``params_checks`` (:meth:`acopfbench.learning.methods.base.Method.check_params`)."""

from __future__ import annotations

import logging
from collections.abc import Mapping
from functools import partial

from acopfbench.core import checks
from acopfbench.core.errors import ConfigError

log = logging.getLogger(__name__)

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
    "label_free": {"loss": partial(checks.choice, options=("primal_dual", "penalty")),
                   "rounds": partial(checks.integer, lo=1), "rho": partial(checks.number, lo=0, lo_open=True),
                   "rho_growth": partial(checks.number, lo=1), "epochs": partial(checks.integer, lo=1),
                   "batch_size": partial(checks.integer, lo=1)},
}

#: Settings every method's group may carry: a plugin's own parameters (checked by its class) and
#: the harness's time limit on fit and predict (:data:`COMMON_CHECKS`).
COMMON = ("params", "timeout_s")

#: The checks of the :data:`COMMON` settings that have one.
COMMON_CHECKS = {"timeout_s": partial(checks.number, lo=0, lo_open=True, none_ok=True)}


class UnknownMethodError(ConfigError):
    pass


def known_methods() -> dict[str, str]:
    """Every method a run can name -> where it comes from: ``built-in`` or ``plugin <package>
    <version>`` (a plugin that reuses a built-in name is ignored, with a warning).  Read from the
    settings list and the entry points, without importing any method (or torch)."""
    from acopfbench.core.plugins import plugin_methods
    out = {name: "built-in" for name in PARAMS}
    for name, p in plugin_methods().items():
        if name in PARAMS:
            log.warning("plugin %s registers the built-in method name %r: ignored (the built-in runs)",
                        p.package, name)
            continue
        out[name] = f"plugin {p.package} {p.version}"
    return out


def unknown_method_message(name: str) -> str:
    known = known_methods()
    builtin = sorted(n for n, w in known.items() if w == "built-in")
    plugins = sorted(f"{n} ({w})" for n, w in known.items() if w != "built-in")
    msg = f"unknown method {name!r}; known methods: {', '.join(builtin)}"
    msg += f"; from plugins: {', '.join(plugins)}" if plugins else " (no method plugin is installed)"
    return msg


def method_checks(name) -> dict | None:
    """The settings checks of method ``name``; None for a method of an installed plugin (its class
    checks its own parameters); :class:`UnknownMethodError` for no such method."""
    if name in PARAMS:
        return PARAMS[name]
    from acopfbench.core.plugins import plugin_methods
    plugins = plugin_methods()
    if name in plugins:
        return None
    known = sorted(PARAMS) + sorted(plugins)
    raise UnknownMethodError(f"method.name={name!r}: unknown method; valid: {', '.join(known)}"
                             f"{checks.nearest_hint(str(name), known)}")


def check_params(name: str, params: Mapping, key: str = "method") -> None:
    """Refuse, before any work, a ``method.*`` setting that method ``name`` does not read or a value
    its check refuses (:class:`ConfigError` naming the key); unset (None) settings are skipped."""
    known = method_checks(name)
    if known is None:
        return
    for k, v in params.items():
        if k == "name" or k in COMMON or v is None or v == {}:
            continue
        if k not in known:
            raise ConfigError(f"{key}.{k}={v!r}: not a setting of method={name} "
                              f"(its settings: {', '.join(sorted(known)) or 'none'})")
        known[k](f"{key}.{k}", v)


def check_method(params: Mapping) -> None:
    """Refuse a ``method`` group no method can run: an unknown ``method.name``, a setting the
    method does not read, or a bad value (``method.timeout_s`` a number > 0 or null, any method)."""
    for k, check in COMMON_CHECKS.items():
        check(f"method.{k}", params.get(k))
    check_params(params.get("name"), params)
