"""The `python -m acopfbench.discover` command line on bad input: exit status 2 and exactly one
line ``error: ...`` on stderr (the files of tests/test_solve.py)."""

from __future__ import annotations

import pytest

from tests.test_solve import BAD, bad_case_files, run_cli


@pytest.mark.parametrize("name", BAD)
def test_bad_file_exits_2_with_one_line(tmp_path, name):
    path, words = bad_case_files(tmp_path)[name]
    p = run_cli("acopfbench.discover", str(path), "--json")
    assert p.returncode == 2, (p.returncode, p.stderr)
    lines = p.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {path}:"), p.stderr
    assert all(w in lines[0] for w in words), lines[0]
    assert p.stdout == ""
