"""Test helper: apply a point of an experiment's ``grid`` in process, as the grid sweeper's job for
that point composes it (``test_schema.py`` and ``test_grid_sweeper.py`` compare the two)."""

from __future__ import annotations

from omegaconf import DictConfig, OmegaConf

from acopfbench.app.cli import CONFIG_PATH


def _method_yaml(name: str):
    """The method group's option ``name`` (``conf/method/<name>.yaml``, or its packaged copy)."""
    from pathlib import Path
    if CONFIG_PATH.startswith("pkg://"):
        from importlib.resources import files
        f = files(CONFIG_PATH[len("pkg://"):]).joinpath("method", f"{name}.yaml")
    else:
        f = Path(CONFIG_PATH) / "method" / f"{name}.yaml"
    if not f.is_file():
        return None
    return OmegaConf.create(f.read_text())


def _apply_grid_point(cfg: DictConfig) -> None:
    """Set ``cfg`` to point ``grid_point`` of its ``grid`` (case, method group option, local_frac):
    the config that the grid sweeper's job for that point composes to (``tests/test_schema.py``
    compares the two)."""
    if cfg.get("grid_point") is None:
        return
    from acopfbench.app.schema import method_group
    if not 0 <= int(cfg.grid_point) < len(cfg.grid):
        raise ValueError(f"grid_point={cfg.grid_point} is outside the grid (0..{len(cfg.grid) - 1})")
    point = dict(cfg.grid[int(cfg.grid_point)])
    name = point.pop("method")
    method = _method_yaml(name)
    if method is None:
        raise ValueError(f"grid point {cfg.grid_point}: no method config {name!r}")
    cfg.method = OmegaConf.merge(method_group(), method, point.pop("method_params", {}))
    for k, v in point.items():
        OmegaConf.update(cfg, k, v, merge=True)
