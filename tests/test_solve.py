"""The `python -m acopfbench.solve` command line: a valid case prints its result; every input
error (bad values, unreadable text) exits with status 2 and exactly one line ``error: ...`` on
stderr, with no traceback.  The bad files are written from the bundled case39 in tmp_path."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CASE39 = REPO / "acopfbench" / "grid" / "cases" / "case39.m"


def run_cli(module: str, *args: str, cwd: Path | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    """``python -m <module> args`` with this checkout on PYTHONPATH and OMP_NUM_THREADS=1."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=timeout,
                          env=env, cwd=cwd)


def bad_case_files(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    """name -> (file, words its one-line error must contain), each a broken copy of case39."""
    text = CASE39.read_text()
    assert "mpc.baseMVA = 100;" in text
    files = {
        "nan-pd": (text + "\nmpc.bus(4,3) = NaN;\n", ("mpc.bus row 4", "column PD = NaN", "expected a finite")),
        "base-zero": (text.replace("mpc.baseMVA = 100;", "mpc.baseMVA = 0;"),
                      (":9: mpc.baseMVA = 0", "expected a finite number > 0")),
        "vmax-below-vmin": (text + "\nmpc.bus(7,12) = 0.9;\n",
                            ("mpc.bus row 7", "VMIN = 0.94 is above VMAX = 0.9", "expected VMIN <= VMAX")),
        "nested-5000": (text.replace("mpc.baseMVA = 100;", "mpc.baseMVA = " + "(" * 5000 + "100" + ")" * 5000 + ";"),
                        (":9:", "nested deeper than 64 levels")),
    }
    out = {}
    for name, (body, words) in files.items():
        p = tmp_path / f"{name}.m"
        p.write_text(body)
        out[name] = (p, words)
    data = text.encode()
    offset = data.index(b"mpc.bus = [")
    p = tmp_path / "invalid-utf8.m"
    p.write_bytes(data[:offset] + b"\xff" + data[offset:])
    out["invalid-utf8"] = (p, (f"invalid UTF-8 at byte offset {offset}", "(byte 0xff)"))
    return out


BAD = ["nan-pd", "base-zero", "vmax-below-vmin", "invalid-utf8", "nested-5000"]


@pytest.mark.parametrize("name", BAD)
def test_bad_file_exits_2_with_one_line(tmp_path, name):
    path, words = bad_case_files(tmp_path)[name]
    p = run_cli("acopfbench.solve", str(path), "--json")
    assert p.returncode == 2, (p.returncode, p.stderr)
    lines = p.stderr.splitlines()
    assert len(lines) == 1, p.stderr
    assert lines[0].startswith(f"error: {path}:"), lines[0]
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert "Traceback" not in p.stderr and p.stdout == ""


def test_unknown_case_exits_2_with_one_line():
    p = run_cli("acopfbench.solve", "no_such_case")
    assert p.returncode == 2 and len(p.stderr.splitlines()) == 1
    assert p.stderr.startswith("error: unknown case 'no_such_case'")


def test_valid_case_solves(tmp_path):
    p = run_cli("acopfbench.solve", str(CASE39), "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["success"] and out["objective"] == pytest.approx(41864.1774, rel=1e-7)
    assert out["max_violation"] <= 1e-5
