"""acopfbench's search-path plugin: the Hydra configs of every installed method plugin (the
``conf`` subpackage of each package registered in the entry-point group ``acopfbench.methods``,
:mod:`acopfbench.core.plugins`) appended to the search path of acopfbench's own entry points, so
``acopfbench method=<plugin's method>`` composes that plugin's ``method/<name>.yaml``."""

from hydra.core.config_search_path import ConfigSearchPath
from hydra.plugins.search_path_plugin import SearchPathPlugin


def _normal(path: str) -> str:
    """A search-path entry comparable with another: ``pkg://`` as given, a folder resolved."""
    from pathlib import Path
    p = path[len("file://"):] if path.startswith("file://") else path
    return p if "://" in p or not p else str(Path(p).resolve())


def _is_acopfbench(search_path: ConfigSearchPath) -> bool:
    """Whether the primary config is acopfbench's (the source tree's ``conf/`` or the packaged copy):
    other Hydra applications in the same environment are left alone."""
    from acopfbench.core.confpath import config_path
    ours = {"pkg://acopfbench.conf", _normal(config_path())}
    return any(_normal(str(el.path or "")) in ours for el in search_path.get_path())


class AcopfbenchMethodsSearchPath(SearchPathPlugin):
    def manipulate_search_path(self, search_path: ConfigSearchPath) -> None:
        if not _is_acopfbench(search_path):
            return
        from acopfbench.core.plugins import plugin_search_paths
        for path in plugin_search_paths():
            search_path.append(provider="acopfbench-method-plugin", path=path)
