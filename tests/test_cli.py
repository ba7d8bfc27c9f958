"""Tests of acopfbench/app/cli.py and the ``acopfbench`` entry point's shell integration: the configs
found from the source checkout, Hydra's help and shell completion named for the application, and
``--cfg job`` composing without running anything."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from acopfbench.app import cli

REPO = Path(__file__).resolve().parents[1]


def run(args, tmp_path: Path, env: dict | None = None):
    full = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1", **(env or {})}
    return subprocess.run([sys.executable, "-m", "acopfbench", *args], cwd=tmp_path, env=full,
                          capture_output=True, text=True, timeout=120)


def test_config_path_is_the_checkouts_conf():
    assert cli.CONFIG_PATH == str(REPO / "conf")
    assert cli.exit_code_for_signal(15) == 143 and cli.exit_code_for_signal(2) == 130


@pytest.mark.slow  # 2.4 s, a subprocess: in make test-slow (make test under 3 minutes on a 2.0 GHz machine)
def test_shell_completion_lists_groups_and_options(tmp_path):
    out = run(["-sc", "query=bash"], tmp_path, env={"COMP_LINE": "acopfbench method="})
    assert out.returncode == 0, out.stderr
    options = out.stdout.split()
    assert {"method=lagrangian", "method=baker2020", "method=oracle"} <= set(options)
    out = run(["-sc", "query=bash"], tmp_path, env={"COMP_LINE": "acopfbench data.n_sam"})
    assert "data.n_samples=" in out.stdout.split()
    install = run(["-sc", "install=bash"], tmp_path)
    assert "hydra_bash_completion" in install.stdout
    assert not any(tmp_path.iterdir())  # nothing written


@pytest.mark.slow  # an end-to-end run of 6-17 s: in make test-slow, so that make test stays under 3 min
def test_help_and_cfg_job_name_the_app_and_run_nothing(tmp_path):
    out = run(["--help"], tmp_path)
    assert out.returncode == 0 and "acopfbench is powered by Hydra" in out.stdout
    out = run(["--cfg", "job", "method=lagrangian", "case=118", "local_frac=0.75"], tmp_path)
    assert out.returncode == 0, out.stderr
    assert "case: '118'" in out.stdout and "local_frac: 0.75" in out.stdout and "variant: faithful" in out.stdout
    out = run(["--cfg", "hydra", "case=118"], tmp_path)
    assert "name: acopfbench" in out.stdout  # the job log is acopfbench.log, not __main__.log
    assert not any(tmp_path.iterdir())


@pytest.mark.slow  # a test of about 5 s: in make test-slow, so that make test stays under 3 min
def test_paper_experiment_without_multirun_is_refused(tmp_path):
    out = run(["experiment=paper", "tracking.enabled=false", f"hydra.run.dir={tmp_path / 'run'}"], tmp_path)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "run it with -m" in lines[0] and "case=22 method=lagrangian local_frac=0.0" in lines[0]
    out = run(["experiment=paper", "grid_point=11", "tracking.enabled=false", f"hydra.run.dir={tmp_path / 'run2'}"],
              tmp_path)
    assert out.returncode == 2 and "case=118 method=lagrangian local_frac=0.75" in out.stderr
