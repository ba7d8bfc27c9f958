"""Models and warm-start methods: the torch MLPs and their training settings, every method the
harness compares (one module per family, the contract in ``methods/base.py``), and the torch and
PyTorch Geometric views of an exported dataset folder.

May import: ``core`` to ``data``.  Public names (imported on first use): see :data:`__all__`.
"""

from acopfbench.core.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    'models': ['MLPRegressor', 'History'],
    'train_config': ['TrainConfig'],
    'methods': ['get_method', 'UnknownMethodError'],
    'folder_dataset': ['ExportedOPFDataset'],
    'heterodata': ['to_heterodata'],
})
