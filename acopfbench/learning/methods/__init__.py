"""The methods, one module each, the contract between a method and the harness (``base``) and their
registry (``registry``: the built-in :data:`METHODS`, found in this package's modules, and the
methods installed by other packages through the entry-point group ``acopfbench.methods``;
the contract: ``docs/METHOD_CONTRACT.md``).

Public names (imported on first use, so that listing the methods imports none of them): see
:data:`__all__`.
"""

from acopfbench.core.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    'base': ['Context', 'InstanceRecord', 'Method', 'Prediction'],
    'registry': ['METHODS', 'PluginLoadError', 'UnknownMethodError', 'get_method', 'known_methods', 'method_origin',
                 'unknown_method_message'],
})
