"""Methods installed by other packages: the entry-point group :data:`METHOD_GROUP` and where each
plugin's Hydra configs are.

A package registers a method by an entry point in its ``pyproject.toml``::

    [project.entry-points."acopfbench.methods"]
    knn = "acopfbench_nn.method:NearestNeighbour"

The entry point's name is the method's name (``method=knn``); its value is the
:class:`~acopfbench.learning.methods.base.Method` subclass.  The plugin's configs live in the
subpackage ``conf`` of the entry point's top-level package (``acopfbench_nn/conf/method/
knn.yaml``), put on Hydra's search path as ``pkg://acopfbench_nn.conf`` by the
search-path plugin ``hydra_plugins/acopfbench_methods``.  Reading the entry points imports nothing
of the plugin: only :func:`config_package` imports its top-level package (to find ``conf``), and only
:func:`acopfbench.learning.methods.get_method` imports the method's class.

The contract a plugin's class must fill: ``docs/METHOD_CONTRACT.md``.
"""

from __future__ import annotations

import importlib.util
import logging
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points

log = logging.getLogger(__name__)

#: The entry-point group through which installed packages register methods.
METHOD_GROUP = "acopfbench.methods"


@dataclass(frozen=True)
class PluginMethod:
    """One method registered through :data:`METHOD_GROUP`: its name, the entry point's value
    (``module:Class``) and the distribution that declared it (name and version)."""

    name: str
    value: str
    package: str
    version: str

    @property
    def module(self) -> str:
        return self.value.split(":", 1)[0]

    @property
    def top_package(self) -> str:
        return self.module.split(".", 1)[0]

    def describe(self) -> str:
        return f"{self.name} (plugin {self.package} {self.version})"


def _plugin(ep: EntryPoint) -> PluginMethod:
    dist = getattr(ep, "dist", None)
    return PluginMethod(name=ep.name, value=ep.value, package=dist.name if dist else "?",
                        version=dist.version if dist else "?")


def plugin_methods() -> dict[str, PluginMethod]:
    """Every method registered in :data:`METHOD_GROUP` by the installed distributions, by name (the
    first distribution on ``sys.path`` wins where two register one name; the other is logged)."""
    out: dict[str, PluginMethod] = {}
    for ep in entry_points(group=METHOD_GROUP):
        p = _plugin(ep)
        if p.name in out and out[p.name].value != p.value:
            log.warning("method %r is registered by %s and by %s; using %s's", p.name, out[p.name].package,
                        p.package, out[p.name].package)
            continue
        out.setdefault(p.name, p)
    return out


def config_package(plugin: PluginMethod) -> str | None:
    """``<top-level package>.conf`` of a plugin when that subpackage exists (its configs), else None."""
    name = f"{plugin.top_package}.conf"
    try:
        return name if importlib.util.find_spec(name) is not None else None
    except (ImportError, ValueError) as exc:  # the plugin's package itself fails to import
        log.warning("method plugin %s: cannot look for its configs in %s: %s", plugin.describe(), name, exc)
        return None


def plugin_search_paths() -> list[str]:
    """The ``pkg://`` search-path entries of every installed plugin's configs, one per package."""
    seen: list[str] = []
    for p in plugin_methods().values():
        pkg = config_package(p)
        if pkg and f"pkg://{pkg}" not in seen:
            seen.append(f"pkg://{pkg}")
    return seen
