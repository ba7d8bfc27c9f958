"""Tests of acopfbench/core/plugins.py, the search-path plugin hydra_plugins/acopfbench_methods and
acopfbench/app/method_check.py: a package that registers a method in the entry-point group
``acopfbench.methods`` and ships ``conf/method/<name>.yaml`` is found, composed and run by name,
with its package and version; an unknown name is refused with the known ones (exit 2).  The
plugins are "installed" by their metadata on sys.path (tests/conftest.py ``fake_install``); the
pip-installed example in a fresh venv is tests/test_example_plugin.py."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from acopfbench.app.method_check import check_method_overrides, method_names
from acopfbench.app.schema import register
from acopfbench.core import plugins
from acopfbench.core.errors import ConfigError, InputError
from acopfbench.learning import methods

from tests.conftest import fake_install

register()

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def nn_on_path(nn_plugin, monkeypatch):
    monkeypatch.syspath_prepend(str(nn_plugin))
    return nn_plugin


def test_an_installed_plugin_is_found_with_its_package_and_version(nn_on_path):
    p = plugins.plugin_methods()["knn"]
    assert (p.package, p.version, p.value) == ("acopfbench-nn", "0.1.0", "acopfbench_nn.method:NearestNeighbour")
    assert plugins.config_package(p) == "acopfbench_nn.conf"
    assert "pkg://acopfbench_nn.conf" in plugins.plugin_search_paths()
    assert methods.known_methods()["knn"] == "plugin acopfbench-nn 0.1.0"
    assert methods.method_origin("knn") == ("acopfbench-nn", "0.1.0")
    assert methods.method_origin("lagrangian")[0] == "acopfbench"


def test_get_method_imports_the_plugins_class(nn_on_path):
    cls = methods.get_method("knn")
    assert issubclass(cls, methods.Method) and cls.__module__ == "acopfbench_nn.method"


def test_the_plugins_config_composes_through_the_search_path(nn_on_path):
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=["method=knn", "method.params.k=3"])
    assert cfg.method.name == "knn" and dict(cfg.method.params) == {"k": 3, "start": "primal"}


def test_the_search_path_is_left_alone_for_other_hydra_apps(nn_on_path, tmp_path):
    from hydra.core.config_search_path import SearchPathQuery  # noqa: F401  (Hydra's own types)
    from hydra._internal.config_search_path_impl import ConfigSearchPathImpl

    from hydra_plugins.acopfbench_methods import AcopfbenchMethodsSearchPath
    other = ConfigSearchPathImpl()
    other.append("main", str(tmp_path))
    AcopfbenchMethodsSearchPath().manipulate_search_path(other)
    assert [e.path for e in other.get_path()] == [str(tmp_path)]
    ours = ConfigSearchPathImpl()
    ours.append("main", str(REPO / "conf"))
    AcopfbenchMethodsSearchPath().manipulate_search_path(ours)
    assert [e.path for e in ours.get_path()] == [str(REPO / "conf"), "pkg://acopfbench_nn.conf"]


def test_unknown_method_names_the_known_ones_and_the_plugins(nn_on_path):
    with pytest.raises(methods.UnknownMethodError) as ei:
        methods.get_method("nope")
    msg = str(ei.value)
    assert isinstance(ei.value, InputError)
    assert msg.startswith("unknown method 'nope'; known methods: baker2020, default, flat")
    assert "label_free" in msg and msg.endswith("from plugins: knn (plugin acopfbench-nn 0.1.0)")


def test_a_plugin_that_cannot_be_imported_is_an_input_error(tmp_path, monkeypatch):
    root = fake_install(tmp_path / "p", "acopfbench-gone", "2.0", REPO / "tests" / "plugins" / "acopfbench_broken",
                        {"gone": "acopfbench_broken:NoSuchClass", "flat": "acopfbench_broken:WrongShape"})
    monkeypatch.syspath_prepend(str(root))
    with pytest.raises(methods.PluginLoadError, match=r"method gone \(plugin acopfbench-gone 2.0\): cannot import "
                                                      r"acopfbench_broken:NoSuchClass: AttributeError"):
        methods.get_method("gone")
    # a plugin may not take a built-in's name: the built-in runs
    assert methods.get_method("flat") is methods.METHODS["flat"]
    assert methods.known_methods()["flat"] == "built-in"


@pytest.mark.parametrize("argv, names", [
    (["method=a"], ["a"]), (["-m", "method=a,b", "case=22"], ["a", "b"]), (["-m", "method=choice(a,b)"], ["a", "b"]),
    (["-m", "method=glob(*)"], []), (["method.params.k=3", "+method.name=x"], []), (["--cfg", "job", "case=22"], []),
])
def test_the_method_names_an_acopfbench_command_line_selects(argv, names):
    assert method_names(argv) == names


def test_the_check_refuses_the_first_unknown_method():
    check_method_overrides(["-m", "method=flat,label_free", "case=22"])
    with pytest.raises(ConfigError, match=r"^method=nearest: unknown method 'nearest'; known methods: "):
        check_method_overrides(["-m", "method=flat,nearest"])


def test_cli_unknown_method_exits_2_listing_the_known_ones(tmp_path):
    """A method no one provides (here a name no plugin registers, so that the test holds where the
    example plugin is installed too) is refused before any job runs, with the known methods."""
    from acopfbench.core.plugins import plugin_methods
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    out = subprocess.run([sys.executable, "-m", "acopfbench", "-m", "method=flat,no_such_method", "case=22",
                          f"hydra.sweep.dir={tmp_path / 'sweep'}", f"tracking.uri=sqlite:///{tmp_path / 'm.db'}"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("acopfbench: error: method=no_such_method: unknown method "
                                                   "'no_such_method'; known methods: baker2020"), out.stderr
    installed = plugin_methods()
    if installed:
        for name, p in installed.items():
            assert f"{name} (plugin {p.package} {p.version})" in lines[0]
    else:
        assert "(no method plugin is installed)" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # nothing ran
