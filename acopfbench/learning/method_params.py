"""The check of a run's ``method`` group before anything heavy is loaded: its name (a built-in
method or an installed plugin's, :mod:`acopfbench.learning.methods.registry`), the settings every
method group may carry (:data:`COMMON_CHECKS`) and the parameters the method's class declares
(``param_defaults``, ``param_checks``: :meth:`acopfbench.learning.methods.base.Method.check_params`).
No table of methods here: each class is the one definition of its parameters.  A built-in method's
module imports torch only where it trains or predicts, so this check imports no torch; a plugin's
class is not imported here (its parameters are checked when the run starts, before any dataset is
built: :func:`acopfbench.bench.contract.method_params`)."""

from __future__ import annotations

from collections.abc import Mapping
from functools import partial

from acopfbench.core import checks
from acopfbench.core.errors import ConfigError
from acopfbench.learning.methods.registry import builtin_or_plugin

#: Settings every method's group may carry: a plugin's own parameters (checked by its class) and
#: the harness's time limit on fit and predict (:data:`COMMON_CHECKS`).
COMMON = ("params", "timeout_s")

#: The checks of the :data:`COMMON` settings that have one.
COMMON_CHECKS = {"timeout_s": partial(checks.number, lo=0, lo_open=True, none_ok=True)}


def check_method(params: Mapping) -> None:
    """Refuse a ``method`` group no method can run: an unknown ``method.name``, a setting the
    method does not read, or a bad value (``method.timeout_s`` a number > 0 or null, any method);
    a :class:`~acopfbench.core.errors.ConfigError` naming the key."""
    for k, check in COMMON_CHECKS.items():
        check(f"method.{k}", params.get(k))
    if not isinstance(params.get("params") or {}, Mapping):
        raise ConfigError(f"method.params={params.get('params')!r}: expected a mapping of the method's "
                          "parameters")
    cls = builtin_or_plugin(params.get("name"))
    if cls is not None:
        cls.check_params(params)
