"""Experiment tracking: the MLflow runs, provenance (environment, git, solver versions), the parent
run and summary of a sweep, and the grid sweeper's point selection.

May import: ``core`` to ``learning`` (in practice only ``core``).  Public names (imported on first use): see :data:`__all__`.
"""

from acopfbench.core.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    'tracker': ['Tracker', 'flatten', 'parent_run_id'],
    'provenance': ['environment', 'standard_tags'],
    'sweep_parent': ['SweepCallback', 'close_open_sweep'],
    'grid_sweeper': ['GridSweeper', 'point_overrides'],
})
