"""Models and warm-start methods: the torch MLPs and their training settings, and every method the
harness compares (one module per family, the contract in ``methods/base.py``).

May import: ``core`` to ``data``.  Public names (imported on first use): see :data:`__all__`.
"""

from acopfbench.core.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    'models': ['MLPRegressor', 'History'],
    'train_config': ['TrainConfig'],
    'methods': ['get_method', 'UnknownMethodError'],
})
