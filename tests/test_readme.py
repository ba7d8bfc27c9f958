"""The README names only files that exist: every source file it names (``*.py``, a config, a
benchmark's results) is in the repository, by its path or, for a bare name, somewhere in it."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

#: Files the README names that runs write (not in the repository) or that live in ../shared/.
OUTPUTS = {"summary.csv", "metrics.json", "manifest.json", "overrides.yaml", "meta.json", "curves.csv",
           "WB5mod.m", "context.json", "config.yaml", "error.txt", "interrupted.txt", "instances.parquet",
           "branches.json", "dataset.json", "croissant.json", "SHA256SUMS", "README.md", "status.json",
           "load_profile.csv", "jobs.json"}


def named_files(text: str) -> set[str]:
    return set(re.findall(r"`([A-Za-z0-9_./-]+\.(?:py|md|yaml|toml|json|csv))`", text))


def test_every_file_the_readme_names_exists():
    tracked = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True).stdout.split()
    if not tracked:  # not a git checkout (an unpacked sdist): the files on disk
        tracked = [p.relative_to(REPO).as_posix() for p in REPO.rglob("*") if p.is_file()]
    names = {Path(t).name for t in tracked} | set(tracked)
    missing = sorted(f for f in named_files((REPO / "README.md").read_text())
                     if f not in names and Path(f).name not in names and Path(f).name not in OUTPUTS
                     and not (REPO / f).exists())
    assert not missing, f"README.md names files that do not exist: {missing}"


def test_the_check_finds_a_missing_file():
    assert named_files("see `acopfbench/nope.py` and `x.txt`") == {"acopfbench/nope.py"}
