"""Experiment tracking: the MLflow runs, provenance (environment, git, solver versions), the parent
run and summary of a sweep, the grid sweeper's point selection, and the check of a store before
MLflow opens it (``store_check``).

May import: ``core`` to ``learning`` (in practice only ``core``).  Public names (imported on first use): see :data:`__all__`.
"""

from acopfbench.core.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    'tracker': ['Tracker', 'flatten', 'parent_run_id'],
    'provenance': ['environment', 'standard_tags', 'valid_commit'],
    'store_check': ['check_store'],
    'sweep_parent': ['SweepCallback', 'close_open_sweep'],
    'grid_sweeper': ['GridSweeper', 'point_overrides'],
})
