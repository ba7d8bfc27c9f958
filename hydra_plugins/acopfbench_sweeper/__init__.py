"""acopfbench's Hydra sweeper plugin (Hydra instantiates plugins only from ``hydra_plugins``):
the grid sweeper of :mod:`acopfbench.tracking.grid_sweeper`, selected by ``conf/experiment/paper.yaml``."""

from acopfbench.tracking.grid_sweeper import GridSweeper as _GridSweeper


class GridSweeper(_GridSweeper):
    """See :class:`acopfbench.tracking.grid_sweeper.GridSweeper`."""


__all__ = ["GridSweeper"]
