"""Labelled datasets: what defines one (the spec and its cache keys, the samples' topology), the
labels of each sampled load, the verified cache folder, the build driver, the training sets drawn
from a dataset, and its export as a self-contained folder (schema, splits, card, Croissant, label
checks) and reading one back.

May import: ``core``, ``grid``, ``opf``, ``certify``, ``discovery``.  Public names (imported on first use): see :data:`__all__`.
"""

from acopfbench.core.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    'spec': ['DatasetSpec'],
    'topology': ['Topology', 'TOPOLOGIES', 'make_topology'],
    'dataset': ['LabelledDataset', 'build_dataset'],
    'labelling': ['Branch', 'sample_loads', 'label_samples'],
    'targets': ['lagrangian_targets'],
    'store': ['DatasetStore'],
    'trainset': ['TrainingSet', 'training_set', 'check_split'],
    'state': ['dual_columns', 'stack_state'],
    'export': ['export_dataset', 'ExportSettings'],
    'folder': ['ExportedFolder'],
    'imported': ['read_exported'],
})
