"""acopfbench's Hydra sweeper plugin (Hydra instantiates plugins only from ``hydra_plugins``):
the grid sweeper of :mod:`acopfbench.sweeper`, selected by ``conf/experiment/paper.yaml``."""

from acopfbench.sweeper import GridSweeper as _GridSweeper


class GridSweeper(_GridSweeper):
    """See :class:`acopfbench.sweeper.GridSweeper`."""


__all__ = ["GridSweeper"]
