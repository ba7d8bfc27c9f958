"""The settings pass of acopfbench/app/settings.py and acopfbench/bench/settings.py (issue 18): every
value of ``model``, ``method``, ``solver.ipopt`` (set on IPOPT itself), ``data``, ``seed`` and
``report``, and every key added with ``+``/``++``, checked on the real composed config before any
network is read or dataset built; each refusal a :class:`ConfigError` naming the key and the value."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from acopfbench.app.schema import RunConfig, register
from acopfbench.app.settings import check_run_config, schema_keys, unknown_keys
from acopfbench.core.errors import ConfigError
from acopfbench.core.jsonout import to_json
from acopfbench.opf.ipopt_options import check_ipopt_options, known_options
from acopfbench.reporting.intervals import check_report_settings

REPO = Path(__file__).resolve().parents[1]
register()


def compose_cfg(*overrides):
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return compose("config", overrides=list(overrides))


def refusal(*overrides) -> str:
    with pytest.raises(ConfigError) as ei:
        check_run_config(compose_cfg(*overrides))
    assert "\n" not in str(ei.value)
    return str(ei.value)


@pytest.mark.parametrize("override, start", [
    ("seed=-1", "seed=-1: expected an integer >= 0"),
    ("data.seed=-2", "data.seed=-2: expected an integer >= 0"),
    ("model.activation=rleu", "model.activation='rleu': expected one of relu, sigmoid, tanh (nearest: relu)"),
    ("model.output=tanh", "model.output='tanh': expected one of linear, sigmoid"),
    ("model.lr=-1", "model.lr=-1.0: expected a finite number > 0"),
    ("model.lr=0", "model.lr=0.0: expected a finite number > 0"),
    ("model.batch_size=0", "model.batch_size=0: expected an integer >= 1"),
    ("model.max_epochs=0", "model.max_epochs=0: expected an integer >= 1"),
    ("model.patience=0", "model.patience=0: expected an integer >= 1"),
    ("model.val_frac=1.0", "model.val_frac=1.0: expected a finite number in [0, 1)"),
    ("model.hidden=[256,0]", "model.hidden=[256, 0]: expected a list of hidden-layer widths"),
    ("model.device=tpu", "model.device='tpu': expected auto, cpu, cuda, cuda:N or mps"),
    ("model.seed=3", "model.seed=3: the networks are seeded with the run's seed=0; set seed=3 instead"),
    ("method.variant=foo", "method.variant='foo': expected one of faithful, box, diffbound, adaptive"),
    ("+method.output_map=bounds", "method.output_map='bounds': not a setting of method=lagrangian (its settings: variant)"),
    ("method.name=lagrangain", "method.name='lagrangain': unknown method; valid: "),
    ("data.sampler.variation=1.5", "data.sampler.variation=1.5: expected a number < 1"),
    ("data.random_starts=-1", "data.random_starts=-1: expected an integer >= 0"),
    ("data.local_choice=best", "data.local_choice='best': expected one of worst, random"),
    ("data.lagrangian_variants=[faithful,boxx]", "data.lagrangian_variants='boxx': expected one of faithful, box"),
    ("data.lagrangian_solve=joint", "data.lagrangian_solve='joint': expected one of None, flat, continuation"),
    ("data.n_samples=0", "data.n_samples=0: too few loads"),
    ("parallel.n_jobs=0", "parallel.n_jobs=0: expected an integer other than 0"),
    ("++data.n_sampels=20", "data.n_sampels=20: no such setting; did you mean data.n_samples?"),
    ("+model.hiden=[3]", "model.hiden=[3]: no such setting; did you mean model.hidden?"),
    ("+method.foo=1", "method.foo=1: not a setting of method=lagrangian (its settings: variant)"),  # its class's check
    ("+solver.ipopt.mu_stratgy=adaptive", "solver.ipopt.mu_stratgy='adaptive': IPOPT has no option 'mu_stratgy' "
                                          "(nearest: mu_strategy)"),
    ("+solver.ipopt.tol=-1", "solver.ipopt.tol=-1: not a valid setting of IPOPT's option tol; expected 0 < tol <= +inf"),
    ("+solver.ipopt.mu_strategy=fast", "solver.ipopt.mu_strategy='fast': not a valid setting of IPOPT's option "
                                       "mu_strategy; expected one of monotone, adaptive"),
    ("+solver.ipopt.tol=abc", "solver.ipopt.tol='abc': the wrong type for IPOPT's option tol"),
])
def test_bad_setting_refused_naming_key_and_value(override, start):
    msg = refusal(override)
    assert msg.startswith(start), msg


def test_a_sampler_setting_is_checked_by_its_class():
    assert refusal("data/sampler=glocal", "data.sampler.l=1.3", "data.sampler.u=1.2").startswith(
        "data.sampler.l=1.3 is above data.sampler.u=1.2")
    assert refusal("data/sampler=glocal", "+data.sampler.sigmaa=0.1").startswith(
        "data.sampler.sigmaa: not a parameter of the glocal sampler (did you mean sigma?)")
    check_run_config(compose_cfg("data/sampler=per_load_uniform", "data.sampler.q=own"))  # a good one passes


def test_the_old_variation_key_names_the_new_one():
    """``data.variation`` moved to ``data.sampler.variation``: Hydra's refusal of the old key becomes
    one line naming the new key (the line the command prints)."""
    from acopfbench.app.cli import override_error_line
    from acopfbench.app.schema import RunConfig
    with pytest.raises(Exception) as ei:
        compose_cfg("data.variation=0.02")
    line = override_error_line(ei.value, RunConfig)
    assert line.startswith("data.variation is now data.sampler.variation") and "\n" not in line


def test_another_methods_setting_or_a_typo_names_the_key():
    """``method.output_map=bounds`` under method=lagrangian: Hydra refuses a key the selected method's
    group does not have, in one line naming the key and the methods that have it; a typo of a
    method's setting names the nearest (the keys the method classes declare)."""
    from acopfbench.app.cli import override_error_line
    from acopfbench.app.schema import RunConfig
    lines = {}
    for override in ("method.output_map=bounds", "method.varaint=box"):
        with pytest.raises(Exception) as ei:
            compose_cfg(override)
        lines[override] = override_error_line(ei.value, RunConfig)
    assert lines["method.output_map=bounds"] == ("method.output_map: not a setting of the selected method "
                                                 "(output_map is a setting of method=baker2020)")
    assert lines["method.varaint=box"].startswith("method.varaint: no such setting; did you mean method.variant?")


def test_gpu_device_on_a_cpu_only_torch_is_refused():
    import torch
    if torch.cuda.is_available():
        pytest.skip("this torch sees a GPU")
    assert refusal("model.device=cuda").startswith("model.device='cuda': this torch ")


@pytest.mark.parametrize("overrides", [(), ("method=baker2020", "method.output_map=bounds"), ("method=iterative",),
                                       ("method=regression_pd",), ("method=lagrangian_relabel", "method.dual=true"),
                                       ("method=oracle",), ("method=oracle_label",), ("experiment=paper",),
                                       ("experiment=atlas",), ("experiment=ci",), ("parallel=dask",),
                                       ("+solver.ipopt.tol=1e-6", "+solver.ipopt.mu_strategy=adaptive"),
                                       ("++extra.note=baseline", "+extra.owner=me"), ("seed=4", "model.device=cpu")])
def test_valid_settings_pass(overrides):
    check_run_config(compose_cfg(*overrides))


def test_free_form_keys_have_their_place():
    cfg = compose_cfg("++extra.note=baseline")
    assert unknown_keys(cfg, RunConfig) == [] and cfg.extra.note == "baseline"
    assert "extra" in schema_keys(RunConfig) and "data.n_samples" in schema_keys(RunConfig)


def test_model_seed_is_the_runs_seed_in_the_saved_config():
    cfg = compose_cfg("seed=7")
    assert cfg.model.seed == 7
    assert OmegaConf.create(OmegaConf.to_yaml(cfg, resolve=True)).model.seed == 7


def test_model_seed_recorded_in_the_jobs_config_yaml(tmp_path):
    from acopfbench.bench.tracked_job import tracked_run
    cfg = compose_cfg("seed=5", "tracking.enabled=false")

    def work():
        raise ValueError("stop here")

    assert tracked_run(cfg, tmp_path, multirun=True, work=work) is None
    assert OmegaConf.load(tmp_path / "config.yaml").model.seed == 5


def test_ipopt_option_check_uses_the_bundled_ipopt():
    names = known_options()
    assert len(names) > 150 and {"tol", "max_iter", "mu_strategy", "bound_relax_factor"} <= set(names)
    check_ipopt_options({"tol": 1e-6, "max_iter": 0, "warm_start_init_point": "yes"})  # a stop is no refusal
    with pytest.raises(ConfigError, match="linear_solver='ma27': refused by IPOPT"):
        check_ipopt_options({"linear_solver": "ma27"})  # accepted by name, fails for want of HSL


@pytest.mark.parametrize("kw, key", [({"level": 1.5}, "report.level=1.5"), ({"level": -0.5}, "report.level=-0.5"),
                                     ({"level": 0.0}, "report.level=0.0"), ({"n_boot": 0}, "report.n_boot=0"),
                                     ({"boot_seed": -1}, "report.boot_seed=-1")])
def test_report_settings_refused(kw, key):
    args = {"n_boot": 100, "level": 0.95, "boot_seed": 0, **kw}
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        check_report_settings(**args)


def test_run_refuses_before_reading_the_network(tmp_path, monkeypatch):
    """A bad value stops :func:`run_job` before the case is read or a dataset folder made."""
    import acopfbench.bench.experiment as experiment

    def no_case(*a, **k):
        raise AssertionError("the network was read")

    monkeypatch.setattr(experiment, "run_network", no_case)
    cfg = compose_cfg("case=118", "model.max_epochs=0", f"data.cache_dir={tmp_path / 'cache'}", "tracking.enabled=false")
    with pytest.raises(ConfigError, match="model.max_epochs=0"):
        experiment.run_job(cfg, tmp_path / "run")
    assert not (tmp_path / "cache").exists()


def test_json_output_is_strict_json():
    text = to_json({"status": "Infeasible", "objective": math.nan, "gap": math.inf, "xs": (1.0, -math.inf)})
    assert text == '{"status": "Infeasible", "objective": null, "gap": null, "xs": [1.0, null]}'


def test_method_settings_are_checked_by_the_methods_class():
    """No list of each method's settings apart from the methods: the settings pass refuses a
    parameter or a value through the class of the selected method (its ``param_defaults`` and
    ``param_checks``; tests/test_method_registry.py), before any dataset is built."""
    assert refusal("method=regression_pd", "method.start_options=fast").startswith(
        "method.start_options='fast': expected one of tuned, warm, near, default")
    assert refusal("method=iterative", "method.rtol=0").startswith("method.rtol=0: expected a finite number > 0")
    assert refusal("method=baker2020", "+method.variant=box").startswith(
        "method.variant='box': not a setting of method=baker2020 (its settings: output_map)")
    from acopfbench.learning import method_params
    assert not hasattr(method_params, "PARAMS")

@pytest.mark.slow  # a 20-load 22-bus run: about 20 s
def test_a_run_checks_its_settings_once(tmp_path, monkeypatch):
    """The settings pass (check_run_settings, check_run_values) runs once per run: the entry point's
    check (app.settings.check_run_config) and the run layer's (run_job, then dataset_spec, which
    checks only the case's resolved size) make one pass over the composed config between them."""
    import acopfbench.bench.settings as bs
    from acopfbench.app.settings import check_run_config
    from acopfbench.bench import experiment
    calls = {"settings": 0, "values": 0}
    real_s, real_v = bs.check_run_settings, bs.check_run_values

    def counting_s(*a, **k):
        calls["settings"] += 1
        return real_s(*a, **k)

    def counting_v(*a, **k):
        calls["values"] += 1
        return real_v(*a, **k)

    monkeypatch.setattr(bs, "check_run_settings", counting_s)
    monkeypatch.setattr(bs, "check_run_values", counting_v)
    monkeypatch.setattr(bs, "_CHECKED", set())
    cfg = compose_cfg("case=22", "method=flat", "data.n_samples=20", "data.certificate=false",
                      "data.lagrangian_variants=[]", f"data.cache_dir={tmp_path / 'cache'}", "tracking.enabled=false",
                      "solver.baselines=[]", "progress=false")
    check_run_config(cfg)
    experiment.run_job(cfg, tmp_path / "run")
    assert calls == {"settings": 1, "values": 1}
    cfg.data.test_frac = 0.2  # a changed config is checked again
    check_run_config(cfg)
    assert calls == {"settings": 2, "values": 2}
