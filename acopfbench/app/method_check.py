"""The ``acopfbench`` command's check of its ``method=`` overrides, before Hydra composes: a name
that no built-in method and no installed plugin provides is refused with the list of known
methods (exit status 2 through :func:`acopfbench.app.cli.run_entry`), instead of Hydra's
"Could not find 'method/<x>'" with status 1."""

from __future__ import annotations

from acopfbench.core.errors import ConfigError


def method_names(argv: list[str]) -> list[str]:
    """The method names the overrides in ``argv`` select (``method=a``, ``method=a,b``,
    ``method=choice(a,b)``); none where the overrides do not parse or select by glob (Hydra then
    reports or expands them itself)."""
    from hydra._internal.utils import get_args_parser
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.core.override_parser.types import ValueType

    args, _ = get_args_parser().parse_known_args(argv)
    try:
        overrides = OverridesParser.create().parse_overrides(list(args.overrides or []))
    except Exception:
        return []
    names: list[str] = []
    for o in overrides:
        if o.key_or_group != "method" or o.package is not None or o.is_delete():
            continue
        if o.is_sweep_override():
            if o.value_type != ValueType.GLOB_CHOICE_SWEEP:
                names += [str(v) for v in o.sweep_string_iterator()]
        else:
            names.append(str(o.value()))
    return names


def check_method_overrides(argv: list[str]) -> None:
    """Raise :class:`ConfigError` for the first ``method=`` value in ``argv`` that names no known
    method (:func:`acopfbench.learning.methods.registry.known_methods`, which imports no method)."""
    names = method_names(argv)
    if not names:
        return
    from acopfbench.learning.methods.registry import known_methods, unknown_method_message
    known = known_methods()
    for n in names:
        if n not in known:
            raise ConfigError(f"method={n}: {unknown_method_message(n)}")
