"""acopfbench's search-path plugin: the Hydra configs of every installed method plugin (the
``conf`` subpackage of each package registered in the entry-point group ``acopfbench.methods``,
:mod:`acopfbench.core.plugins`) appended to the search path of acopfbench's own entry points, so
``acopfbench method=<plugin's method>`` composes that plugin's ``method/<name>.yaml``."""

from hydra.core.config_search_path import ConfigSearchPath
from hydra.plugins.search_path_plugin import SearchPathPlugin


def _is_acopfbench(search_path: ConfigSearchPath) -> bool:
    """Whether the primary config is acopfbench's (the source tree's ``conf/`` or the packaged copy):
    other Hydra applications in the same environment are left alone."""
    from pathlib import Path

    from acopfbench.core.confpath import config_path
    ours = {"pkg://acopfbench.conf", str(Path(config_path()).resolve()) if "://" not in config_path() else config_path()}
    for el in search_path.get_path():
        p = str(el.path or "")
        p = p[len("file://"):] if p.startswith("file://") else p
        if p in ours or ("://" not in p and p and str(Path(p).resolve()) in ours):
            return True
    return False


class AcopfbenchMethodsSearchPath(SearchPathPlugin):
    def manipulate_search_path(self, search_path: ConfigSearchPath) -> None:
        if not _is_acopfbench(search_path):
            return
        from acopfbench.core.plugins import plugin_search_paths
        for path in plugin_search_paths():
            search_path.append(provider="acopfbench-method-plugin", path=path)
