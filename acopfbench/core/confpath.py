"""Where the Hydra configs are: the source tree's ``conf/`` or the copy shipped in the wheel.

Kept apart from :mod:`acopfbench.app.cli` so that library code (``cases.case_defaults``) can find the
primary config without importing the command-line layer.
"""

from __future__ import annotations

from pathlib import Path

_ROOT = Path(__file__).resolve().parents[2]


def config_path() -> str:
    """The Hydra ``config_path`` of the entry points: ``<checkout>/conf`` when this package runs
    from its source tree, else the packaged copy ``pkg://acopfbench.conf``."""
    src = _ROOT / "conf"
    if (_ROOT / "pyproject.toml").is_file() and (src / "config.yaml").is_file():
        return str(src)
    return "pkg://acopfbench.conf"
