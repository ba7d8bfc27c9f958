"""A Hydra sweeper for grids that are a union of Cartesian blocks (``experiment=paper``).

The paper's grid (22-bus 5 local fractions x 2 methods, 118-bus 3 x 2, 39-bus 4 methods) is not
one Cartesian product, so Hydra's basic sweeper cannot express it.  :class:`GridSweeper` is the
basic sweeper with one addition: when the composed config has a non-empty ``grid`` (a list of
points, each a mapping of config keys such as ``case``, ``method``, ``local_frac``), every point
becomes one job whose overrides *are* the point's values (``case=118 method=lagrangian
local_frac=0.75``), so that each job's ``.hydra/config.yaml`` and ``overrides.yaml`` hold what it
ran, and ``acopfbench --cfg job <those overrides>`` shows it.  Command-line overrides of a grid key
select points (``-m experiment=paper case=118`` runs the six 118-bus jobs; ``grid_point=10,11``
selects by index); any other sweep (``seed=0,1``) is crossed with the selected points.  Without a
grid it is the basic sweeper.
"""

from __future__ import annotations

import itertools
import logging
from pathlib import Path
from typing import Any, List, Optional

from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.plugins.sweeper import Sweeper
from omegaconf import OmegaConf

from acopfbench.core.errors import ConfigError

log = logging.getLogger(__name__)

GRID_INDEX_KEY = "grid_point"


def point_overrides(point: dict) -> list[str]:
    """The command-line overrides of one grid point, e.g. ``['case=118', 'method=lagrangian',
    'local_frac=0.75']`` (a group such as ``method`` by its option name; nested mappings as dotted
    keys)."""
    out = []
    for k, v in point.items():
        if isinstance(v, dict):
            out += [f"{k}.{kk}={_value(vv)}" for kk, vv in v.items()]
        else:
            out.append(f"{k}={_value(v)}")
    return out


def _value(v) -> str:
    """``v`` in Hydra's override syntax: ``null``, a list ``[a,b]``, a mapping ``{k:v}`` (e.g.
    ``modify=[{vm:[0.9,1.1]}]``), else its text (case=118: the schema keeps case a string)."""
    if v is None:
        return "null"
    if OmegaConf.is_config(v):
        v = OmegaConf.to_container(v)
    if isinstance(v, dict):
        return "{" + ",".join(f"{k}:{_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(_value(x) for x in v) + "]"
    return str(v)


def _same(a, b) -> bool:
    try:
        return float(a) == float(b)
    except (TypeError, ValueError):
        return str(a) == str(b)


def select_points(grid: list[dict], filters: dict[str, list[str]]) -> list[tuple[int, dict]]:
    """The points (index, point) whose values match every filter (key -> accepted values);
    ``grid_point`` filters by index."""
    chosen = []
    for i, p in enumerate(grid):
        ok = True
        for key, values in filters.items():
            have = i if key == GRID_INDEX_KEY else p.get(key)
            if not any(_same(have, v) for v in values):
                ok = False
                break
        if ok:
            chosen.append((i, p))
    return chosen


def job_overrides(config, arguments: list[str], params: dict | None, parser) -> list[list[str]]:
    """Every job's overrides, in launch order, of the sweep of ``config`` with the command-line
    ``arguments`` and the sweeper's ``params`` (``hydra.sweeper.params``): the grid's selected points
    crossed with the other sweeps, or, without a grid, Hydra's basic sweeper's product
    (:meth:`BasicSweeper.split_arguments`).  ``parser``: Hydra's override parser."""
    params_conf = [f"{k}={v}" for k, v in (params or {}).items()]
    grid = config.get("grid")
    grid = OmegaConf.to_container(grid, resolve=True) if OmegaConf.is_config(grid) else list(grid or [])
    if not grid:
        return BasicSweeper.split_arguments(parser.parse_overrides(params_conf + list(arguments)), None)[0]
    keys = {k for p in grid for k in p} | {GRID_INDEX_KEY}
    filters: dict[str, list[str]] = {}
    rest: list[str] = []
    for arg, ov in zip(arguments, parser.parse_overrides(arguments)):
        key = ov.get_key_element()
        if key in keys:
            filters[key] = (list(ov.sweep_string_iterator()) if ov.is_sweep_override()
                            else [ov.get_value_element_as_str()])
        else:
            rest.append(arg)
    points = select_points(grid, filters)
    if not points:
        asked = " ".join(f"{k}={','.join(v)}" for k, v in filters.items())
        raise ConfigError(f"no point of the grid matches {asked}; "
                          f"the grid has {len(grid)} points over {', '.join(sorted(keys - {GRID_INDEX_KEY}))}")
    # the other overrides (and hydra.sweeper.params) as the basic sweeper would cross them
    others = BasicSweeper.split_arguments(parser.parse_overrides(params_conf + rest), None)[0] or [[]]
    return [point_overrides(p) + list(o) for (_, p), o in itertools.product(points, others)]


#: The sweepers whose jobs :func:`plan_jobs` knows (Hydra's basic sweeper and this one).
PLANNED_SWEEPERS = ("hydra._internal.core_plugins.basic_sweeper.BasicSweeper",
                    "hydra_plugins.acopfbench_sweeper.GridSweeper", "acopfbench.tracking.grid_sweeper.GridSweeper")


def plan_jobs(config) -> list[list[str]] | None:
    """The jobs a multirun of ``config`` (its ``hydra.overrides.task``, ``hydra.sweeper``) will
    launch, as :func:`job_overrides` gives them to the sweeper, known before the sweeper starts;
    None for another sweeper or a sweep that cannot be expanded without Hydra's config loader
    (``glob(...)``)."""
    try:
        sweeper = config.hydra.get("sweeper") or {}
        if str(sweeper.get("_target_")) not in PLANNED_SWEEPERS:
            return None
        params = sweeper.get("params")
        params = OmegaConf.to_container(params, resolve=False) if OmegaConf.is_config(params) else dict(params or {})
        arguments = list(OmegaConf.to_container(config.hydra.overrides.task, resolve=False))
        return job_overrides(config, arguments, params, OverridesParser.create())
    except Exception:  # the sweeper itself reports what it cannot expand
        log.debug("the jobs of this sweep are not known before it starts", exc_info=True)
        return None


class GridSweeper(BasicSweeper):
    """Hydra's basic sweeper, plus the grid of ``grid`` (see the module's docstring)."""

    def __init__(self, max_batch_size: Optional[int] = None, params: Optional[dict] = None) -> None:
        # BasicSweeper.__init__ calls super(BasicSweeper, self), which fails when Hydra's plugin
        # scan has re-imported that module (a second BasicSweeper class): set its fields here
        Sweeper.__init__(self)
        self.overrides = None
        self.batch_index = 0
        self.max_batch_size = max_batch_size
        self.params = params or {}
        self.hydra_context = None
        self.config = None
        self.launcher = None

    def sweep(self, arguments: List[str]) -> Any:
        if not (self.config.get("grid") or []):
            return super().sweep(arguments)
        parser = OverridesParser.create(config_loader=self.hydra_context.config_loader)
        jobs = job_overrides(self.config, arguments, self.params, parser)
        log.info("grid sweep: %d jobs of a grid of %d points", len(jobs), len(self.config.grid))
        chunks = [jobs] if not self.max_batch_size else list(self.split_overrides_to_chunks(jobs, self.max_batch_size))
        self.overrides = chunks
        sweep_dir = Path(self.config.hydra.sweep.dir)
        sweep_dir.mkdir(parents=True, exist_ok=True)
        OmegaConf.save(self.config, sweep_dir / "multirun.yaml")
        returns, idx = [], 0
        while not self.is_done():
            batch = self.get_job_batch()
            self.validate_batch_is_legal(batch)
            results = self.launcher.launch(batch, initial_job_idx=idx)
            for r in results:
                _ = r.return_value  # raises when a job failed (as the basic sweeper does)
            idx += len(batch)
            returns.append(results)
        return returns
