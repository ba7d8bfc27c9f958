"""One definition of each method (issue 28): a built-in method is its module (the class, its
parameters with their defaults and checks, what it needs of the dataset), its
``conf/method/<name>.yaml`` and its test.  The registry finds it in the modules of
acopfbench/learning/methods/ (:mod:`acopfbench.learning.methods.registry`) without importing any
method to list the names; the settings pass checks its parameters through its class, without
torch; the run layer asks the class what the dataset must hold instead of testing names."""

from __future__ import annotations

import ast
import importlib
import json
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from acopfbench.app.schema import register
from acopfbench.core.errors import ConfigError
from acopfbench.learning.method_params import check_method
from acopfbench.learning.methods import METHODS, Method
from acopfbench.learning.methods import registry
from acopfbench.opf.start import START_KINDS

register()

REPO = Path(__file__).resolve().parents[1]
CONF_DIR = REPO / "conf"
PKG = REPO / "acopfbench"


def method_yaml(name: str) -> dict:
    return OmegaConf.to_container(OmegaConf.load(CONF_DIR / "method" / f"{name}.yaml"))


def compose_cfg(*overrides):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("config", overrides=list(overrides))


# ------------------------------------------------------------------------------------------------
# the registry: found in the modules, names without an import
# ------------------------------------------------------------------------------------------------

def test_the_names_read_from_the_sources_are_the_classes_the_modules_define():
    """The names the registry reads from the sources (no import) are exactly the Method subclasses
    with a name of their own that importing every module of the package finds."""
    pkg = importlib.import_module("acopfbench.learning.methods")
    found = {}
    for info in pkgutil.iter_modules(pkg.__path__):
        mod = importlib.import_module(f"{pkg.__name__}.{info.name}")
        for obj in vars(mod).values():
            if (isinstance(obj, type) and issubclass(obj, Method) and obj is not Method
                    and obj.__module__ == mod.__name__ and "name" in obj.__dict__):
                found[obj.name] = obj
    assert found == {name: METHODS[name] for name in METHODS}
    assert set(registry.builtin_modules()) == set(found)
    assert {"lagrangian", "baker2020", "flat", "oracle", "label_free", "regression_pd"} <= set(found)


def test_every_builtin_method_has_its_config_and_its_config_names_it():
    assert {p.stem for p in (CONF_DIR / "method").glob("*.yaml")} == set(METHODS)
    for name in METHODS:
        assert method_yaml(name)["name"] == name


def test_a_class_name_is_read_from_the_class_body_only():
    src = ('class A(Method):\n    name = "a"\n    kind = "acopf"\n'
           'class _Helper:\n    pass\n'
           'class B(A):\n    """doc"""\n    name: str = "annotated, not a method name"\n'
           'def f():\n    class C:\n        name = "nested"\n')
    assert registry.class_names(src) == ["a"]


def test_listing_and_checking_the_methods_imports_no_torch():
    """``acopfbench method=<x>`` lists the methods before Hydra composes (no method imported at
    all); the settings pass checks a built-in's parameters through its class, and the run layer asks
    it what the dataset needs, and neither imports torch (a method imports it where it trains)."""
    code = (
        "import sys, json\n"
        "from acopfbench.learning.methods.registry import known_methods, METHODS\n"
        "names = sorted(known_methods())\n"
        "listed = [m for m in sys.modules if m.startswith('acopfbench.learning.methods.')]\n"
        "from acopfbench.learning.method_params import check_method\n"
        "from omegaconf import OmegaConf\n"
        "for n in names:\n"
        "    g = {'name': n, 'timeout_s': None, 'params': {}, **OmegaConf.to_container("
        "OmegaConf.load(f'conf/method/{n}.yaml'))}\n"
        "    check_method(g)\n"
        "    METHODS[n].dataset_needs(METHODS[n].resolve_params(g))\n"
        "print(json.dumps({'names': names, 'listed': listed, 'torch': 'torch' in sys.modules}))\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["names"] == sorted(METHODS)
    assert got["listed"] == ["acopfbench.learning.methods.registry"]  # listing imported no method
    assert got["torch"] is False


# ------------------------------------------------------------------------------------------------
# each class declares its parameters; its config lists the same keys and defaults
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(METHODS))
def test_the_config_lists_the_parameters_the_class_declares(name):
    """The class is the one definition of its parameters: ``param_defaults`` (every built-in
    declares them, ``{}`` for none) equal its config's keys and values (of the same types), each
    check is of a declared parameter and accepts its default."""
    cls = METHODS[name]
    assert isinstance(cls.param_defaults, dict), f"{name}: declares no param_defaults"
    own = {k: v for k, v in method_yaml(name).items() if k != "name"}
    assert own == cls.param_defaults
    assert all(type(own[k]) is type(v) for k, v in cls.param_defaults.items())
    assert set(cls.param_checks) <= set(cls.param_defaults)
    cls.check_params({"name": name, **cls.param_defaults})
    check_method(OmegaConf.to_container(compose_cfg(f"method={name}").method))


@pytest.mark.parametrize("group, start", [
    ({"name": "lagrangian", "variant": "boxx"}, "method.variant='boxx': expected one of faithful, box, diffbound, adaptive"),
    ({"name": "lagrangian", "varaint": "box"}, "method.varaint='box': not a setting of method=lagrangian (its settings: "
                                               "variant) (nearest: variant)"),
    ({"name": "flat", "dual": True}, "method.dual=True: not a setting of method=flat (its settings: none)"),
    ({"name": "iterative", "max_rounds": 0}, "method.max_rounds=0: expected an integer >= 1"),
    ({"name": "regression_pd", "start_options": "fast"}, "method.start_options='fast': expected one of tuned, warm, "
                                                         "near, default"),
    ({"name": "label_free", "rho_growth": 0.5}, "method.rho_growth=0.5: expected a finite number >= 1"),
    ({"name": "oracle", "params": {"dual": 1}}, "method.params.dual=1: expected true or false"),
    ({"name": "flat", "timeout_s": 0}, "method.timeout_s=0: expected a finite number > 0"),
    ({"name": "flat", "params": 3}, "method.params=3: expected a mapping"),
])
def test_a_bad_parameter_is_refused_naming_its_key(group, start):
    with pytest.raises(ConfigError) as ei:
        check_method(group)
    assert str(ei.value).startswith(start), str(ei.value)


def test_the_checks_accept_exactly_the_methods_own_choices():
    """No copy of a list of choices: the Lagrangian variants are the partial Lagrangian's, the
    start presets regression_pd's own."""
    from acopfbench.learning.methods.regression_pd import START_PRESETS
    from acopfbench.opf.lagrangian import VARIANTS
    for name in ("lagrangian", "lagrangian_relabel", "iterative"):
        for v in VARIANTS:
            METHODS[name].check_params({"name": name, "variant": v})
    for p in START_PRESETS:
        METHODS["regression_pd"].check_params({"name": "regression_pd", "start_options": p})


def test_a_method_is_built_with_its_defaults_and_checks_them():
    cls = METHODS["iterative"]
    m = cls({"max_rounds": 3}, ctx=None)
    assert m.params == {"variant": "faithful", "max_rounds": 3, "rtol": cls.param_defaults["rtol"]}
    with pytest.raises(ConfigError, match=r"^method.variant='nope': expected one of faithful"):
        cls({"variant": "nope"}, ctx=None)
    # the harness's resolution: defaults, then the group's keys (null kept), then params
    assert METHODS["label_free"].resolve_params({"name": "label_free", "timeout_s": 5.0, "params": {},
                                                 "epochs": None})["epochs"] is None


# ------------------------------------------------------------------------------------------------
# the dataset a method needs: asked of its class
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("overrides, variants", [
    ((), ["faithful"]), (("method.variant=box",), ["faithful", "box"]),
    (("method=lagrangian_relabel", "method.variant=diffbound"), ["faithful", "diffbound"]),
    (("method=iterative", "method.variant=box"), ["faithful"]),  # it solves its Lagrangian itself
    (("method=flat", "data.lagrangian_variants=[box]"), ["box"]),
])
def test_the_dataset_computes_the_lagrangian_targets_the_method_needs(overrides, variants):
    from acopfbench.bench.run_data import method_needs
    cfg = compose_cfg(*overrides)
    got = list(cfg.data.lagrangian_variants)
    for v in method_needs(cfg).get("lagrangian_variants", ()):
        if v not in got:
            got.append(v)
    assert got == variants


def test_a_method_needs_nothing_of_the_dataset_by_default():
    assert Method.dataset_needs({}) == {}
    assert METHODS["flat"].dataset_needs({}) == {} and METHODS["baker2020"].dataset_needs({"output_map": "labels"}) == {}
    assert METHODS["lagrangian"].dataset_needs({"variant": "box"}) == {"lagrangian_variants": ["box"]}


# ------------------------------------------------------------------------------------------------
# no other place knows them
# ------------------------------------------------------------------------------------------------

def _string_constants(path: Path) -> set[str]:
    return {n.value for n in ast.walk(ast.parse(path.read_text())) if isinstance(n, ast.Constant)
            and isinstance(n.value, str)}


def test_the_run_layer_names_no_method():
    """acopfbench/bench/ decides nothing by a method's name: no built-in method's name is a string
    literal there.  The names that are also starts (flat, default, random: ``START_KINDS``) are
    left out: in the run layer they name the paired baselines' starts (``solver.baselines``)."""
    names = set(METHODS) - set(START_KINDS)
    assert {"lagrangian", "lagrangian_relabel", "baker2020", "oracle"} <= names
    hits = {f"{p.relative_to(REPO)}: {sorted(_string_constants(p) & names)}"
            for p in sorted((PKG / "bench").rglob("*.py")) if _string_constants(p) & names}
    assert not hits, hits


def test_no_table_of_the_methods_parameters():
    """No ``PARAMS`` table in the package, and no mapping keyed by several built-in methods' names
    in the layers that build, check and run a method (learning, bench, app)."""
    names = set(METHODS)
    bad = []
    for p in sorted(PKG.rglob("*.py")):
        tree = ast.parse(p.read_text())
        for node in ast.walk(tree):
            if isinstance(node, (ast.Assign, ast.AnnAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                if any(isinstance(t, ast.Name) and t.id == "PARAMS" for t in targets):
                    bad.append(f"{p.relative_to(REPO)}:{node.lineno}: PARAMS")
            if isinstance(node, ast.Dict) and p.relative_to(PKG).parts[0] in ("learning", "bench", "app"):
                keys = {k.value for k in node.keys if isinstance(k, ast.Constant) and isinstance(k.value, str)}
                if len(keys & names) >= 2:
                    bad.append(f"{p.relative_to(REPO)}:{node.lineno}: a dict keyed by {sorted(keys & names)}")
    assert not bad, bad


def test_the_metrics_baselines_are_the_baseline_starts():
    from acopfbench.bench.metrics import BASELINES
    from acopfbench.opf.start import BASELINE_KINDS
    assert BASELINES is BASELINE_KINDS


def test_a_point_is_the_same_whether_its_run_logged_other_methods_settings_as_none():
    """Runs logged before the method group became open carry every method's settings, None where
    theirs has none (``method.variant=None`` for baker2020): the same point as a run logging its
    method's parameters only."""
    from acopfbench.reporting.run_reader import point_key
    new = {"case": "22", "method.name": "baker2020", "method.output_map": "bounds", "local_frac": "0.5", "seed": "1"}
    old = {**new, "method.variant": "None", "method.dual": "None", "method.timeout_s": "None", "seed": "2"}
    assert point_key(old) == point_key(new)
    assert point_key({**new, "method.output_map": "labels"}) != point_key(new)
