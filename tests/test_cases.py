"""The case registry's helpers: the per-case dataset defaults come from conf/config.yaml."""

from __future__ import annotations

from omegaconf import OmegaConf

from acopfbench.grid.cases import case_defaults
from acopfbench.core.confpath import config_path


def test_case_defaults_read_from_the_primary_config():
    yaml = OmegaConf.to_container(OmegaConf.load(f"{config_path()}/config.yaml").case_defaults)
    assert case_defaults("case118mod") == yaml["case118mod"] == {"n_samples": 1900, "variation": 0.005,
                                                                 "lagrangian_solve": "continuation"}
    assert case_defaults("22") == case_defaults("case22loop") == {"n_samples": 4000, "variation": 0.01}
    assert case_defaults("/some/other.m") == {}
