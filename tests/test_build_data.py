"""The `python -m acopfbench.build_data` Hydra app on bad input: its task function turns every
InputError into exit status 2 and exactly one line ``error: ...`` on stderr, and Hydra adds
nothing (no "Error executing job", no traceback), before any dataset is built."""

from __future__ import annotations

import pytest

from tests.test_solve import bad_case_files, run_cli


@pytest.mark.parametrize("name", ["nan-pd", "invalid-utf8"])
def test_bad_case_exits_2_with_one_line(tmp_path, name):
    path, words = bad_case_files(tmp_path)[name]
    p = run_cli("acopfbench.build_data", f"case={path}", f"hydra.run.dir={tmp_path}/run",
                f"data.cache_dir={tmp_path}/datasets", cwd=tmp_path)
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert p.stderr.splitlines() == [p.stderr.splitlines()[0]] and p.stderr.startswith(f"error: {path}:"), p.stderr
    assert all(w in p.stderr for w in words), p.stderr
    assert p.stdout == ""
    assert not (tmp_path / "datasets").exists()


def test_unknown_case_exits_2_with_one_line(tmp_path):
    p = run_cli("acopfbench.build_data", "case=no_such_case", f"hydra.run.dir={tmp_path}/run",
                f"data.cache_dir={tmp_path}/datasets", cwd=tmp_path)
    assert p.returncode == 2 and len(p.stderr.splitlines()) == 1, p.stderr
    assert p.stderr.startswith("error: ") and "no_such_case" in p.stderr
