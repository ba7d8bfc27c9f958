"""The exported folder read without acopfbench (benchmarks/check_export_consumers.py): in fresh
venvs with only datasets + pyarrow + pandas, and only mlcroissant, the card's row counts, every
Parquet file, ``mlcroissant validate`` and a 5-record ``mlcroissant load``.  Slow, and it needs
PyPI the first time: it runs where ``$ACOPFBENCH_CONSUMER_VENVS`` names the folder of the two venvs
(created there when absent)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO

VENVS = os.environ.get("ACOPFBENCH_CONSUMER_VENVS")


@pytest.mark.slow
@pytest.mark.skipif(not VENVS, reason="set ACOPFBENCH_CONSUMER_VENVS to the folder of the consumer venvs")
def test_datasets_pandas_and_mlcroissant_read_the_export(export22):
    p = subprocess.run([sys.executable, str(REPO / "benchmarks" / "check_export_consumers.py"), str(export22.folder),
                        "--venvs", str(Path(VENVS))], capture_output=True, text=True, timeout=1800)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert "5 records printed" in p.stdout and "MISMATCH" not in p.stdout
