"""The registry of methods (name -> class): the built-in :data:`METHODS` and the methods installed by
other packages through the entry-point group ``acopfbench.methods`` (:mod:`acopfbench.core.plugins`;
the contract: ``docs/METHOD_CONTRACT.md``).

The built-in methods are found, not listed: a built-in method is a class at the top level of a
module of this package (``base`` and ``registry`` aside) whose body sets its name,
``name = "<name>"``.  The names are read from the modules' source (:func:`builtin_modules`, no
import: listing the methods, as ``acopfbench method=<x>`` does before Hydra composes, imports no
method, no torch); a class is imported when it is first asked for (:data:`METHODS`).  So a new
built-in method is its module, its ``conf/method/<name>.yaml`` and its test, nothing else.
"""

from __future__ import annotations

import ast
import functools
import importlib
import logging
import pkgutil
from collections.abc import Iterator, Mapping
from pathlib import Path

from acopfbench.core.checks import nearest_hint
from acopfbench.core.errors import ConfigError, InputError
from acopfbench.core.plugins import plugin_methods

log = logging.getLogger(__name__)

#: The modules of this package that hold no method: the contract and this registry.
NOT_METHOD_MODULES = ("base", "registry")


class UnknownMethodError(ConfigError):
    pass


class PluginLoadError(InputError):
    """An installed plugin's method class that cannot be imported or is no :class:`Method`."""


def class_names(source: str) -> list[str]:
    """The names that the top-level classes of module source ``source`` set in their body
    (``name = "<name>"``), in order."""
    out = []
    for node in ast.parse(source).body:
        if not isinstance(node, ast.ClassDef):
            continue
        for stmt in node.body:
            if (isinstance(stmt, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "name" for t in stmt.targets)
                    and isinstance(stmt.value, ast.Constant) and isinstance(stmt.value.value, str)):
                out.append(stmt.value.value)
    return out


@functools.lru_cache(maxsize=None)
def builtin_modules() -> dict[str, str]:
    """Every built-in method's name -> the module that defines it, read from the sources of this
    package's modules (nothing imported); two modules that define one name are refused."""
    here = Path(__file__).resolve().parent
    out: dict[str, str] = {}
    for info in sorted(pkgutil.iter_modules([str(here)]), key=lambda m: m.name):
        if info.ispkg or info.name in NOT_METHOD_MODULES or info.name.startswith("_"):
            continue
        module = f"{__package__}.{info.name}"
        for name in class_names((here / f"{info.name}.py").read_text(encoding="utf-8")):
            if name in out and out[name] != module:
                raise RuntimeError(f"built-in method {name!r} is defined in {out[name]} and in {module}")
            out[name] = module
    return out


def builtin_class(name: str, module: str):
    """The class of built-in method ``name`` in ``module`` (imported now)."""
    from acopfbench.learning.methods.base import Method
    mod = importlib.import_module(module)
    for obj in vars(mod).values():
        if (isinstance(obj, type) and issubclass(obj, Method) and obj.__module__ == mod.__name__
                and obj.__dict__.get("name") == name):
            return obj
    raise RuntimeError(f"{module} sets name = {name!r} in no subclass of Method")


class BuiltinMethods(Mapping):
    """The built-in methods, name -> class: the names from :func:`builtin_modules` (no import), each
    class imported on first use; :attr:`classes` holds those imported (a test may add one there)."""

    def __init__(self) -> None:
        self.classes: dict[str, type] = {}

    def __getitem__(self, name: str):
        if name not in self.classes:
            module = builtin_modules().get(name)
            if module is None:
                raise KeyError(name)
            self.classes[name] = builtin_class(name, module)
        return self.classes[name]

    def __contains__(self, name) -> bool:
        return name in self.classes or name in builtin_modules()

    def __iter__(self) -> Iterator[str]:
        return iter({**builtin_modules(), **self.classes})

    def __len__(self) -> int:
        return len({**builtin_modules(), **self.classes})


#: The built-in methods, name -> class (imported on first use).
METHODS = BuiltinMethods()


def known_methods() -> dict[str, str]:
    """Every method a run can name -> where it comes from: ``built-in`` or ``plugin <package>
    <version>`` (a plugin that reuses a built-in name is ignored, with a warning).  Read from the
    sources and the entry points, without importing any method (or torch)."""
    out = {name: "built-in" for name in METHODS}
    for name, p in plugin_methods().items():
        if name in METHODS:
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


def builtin_or_plugin(name) -> type | None:
    """The class of built-in method ``name`` (imported now), None for a method of an installed
    plugin (not imported), :class:`UnknownMethodError` for no such method."""
    if name in METHODS:
        return METHODS[name]
    plugins = plugin_methods()
    if name in plugins:
        return None
    known = sorted(METHODS) + sorted(plugins)
    raise UnknownMethodError(f"method.name={name!r}: unknown method; valid: {', '.join(known)}"
                             f"{nearest_hint(str(name), known)}")


def get_method(name: str):
    """The class of method ``name``: built-in, else the installed plugin's (imported now)."""
    if name in METHODS:
        return METHODS[name]
    p = plugin_methods().get(name)
    if p is None:
        raise UnknownMethodError(unknown_method_message(name))
    from importlib.metadata import EntryPoint

    from acopfbench.learning.methods.base import Method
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
        from acopfbench.core.versions import __version__
        return "acopfbench", __version__
    p = plugin_methods().get(name)
    return (p.package, p.version) if p is not None else ("?", "?")


def builtin_parameters() -> list[str]:
    """Every parameter some built-in method declares (each class imported; for a typo's hint)."""
    return sorted({p for name in METHODS for p in (METHODS[name].param_defaults or {})})


def topology_methods() -> list[str]:
    """The built-in methods that may run where the topology varies (``takes_topology`` or
    ``topology_agnostic``, :class:`~acopfbench.learning.methods.base.Method`), by name (each class
    imported; no built-in's module imports torch at module level)."""
    return sorted(n for n in METHODS if METHODS[n].takes_topology or METHODS[n].topology_agnostic)


def check_topology(cls, name: str, topology: str) -> None:
    """Refuse, before any work, method ``name`` (class ``cls``) that neither takes the topology nor
    needs none on a dataset whose topology varies (``topology`` not ``fixed``): one
    :class:`ConfigError` line naming the method and the topology."""
    if topology == "fixed" or getattr(cls, "takes_topology", False) or getattr(cls, "topology_agnostic", False):
        return
    raise ConfigError(f"method={name} does not take the topology (its class sets neither takes_topology nor "
                      f"topology_agnostic) and data.topology={topology} takes an element out per sample: run it on "
                      f"data/topology=fixed, or choose a method that takes the topology or needs none "
                      f"(built in: {', '.join(topology_methods())})")
