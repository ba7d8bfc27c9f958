"""Errors, tolerances, progress reporting, thread settings and where the configs are: what every
other layer shares.

May import: the standard library and tqdm only.  Public names (imported on first use): see :data:`__all__`.
"""

from acopfbench.core.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    'errors': ['InputError', 'ConfigError', 'CacheIntegrityError', 'DatasetError', 'NetworkError', 'CertificateError', 'ReportError',
               'MethodError', 'MethodContractError'],
    'progress': ['Progress', 'Interrupted', 'emit_metrics', 'stage'],
    'threads': ['one_thread_per_process', 'one_thread_env'],
    'confpath': ['config_path'],
    'versions': ['package_versions', 'ipopt_version', 'dataset_software'],
})
