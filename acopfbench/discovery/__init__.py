"""Finding the distinct local optima of an ACOPF at one load: the start strategies, their parallel
runner, and the grouping of solutions into optima.

May import: ``core``, ``grid``, ``opf``, ``certify``.  Public names (imported on first use): see :data:`__all__`.
"""

from acopfbench.core.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    'search': ['discover', 'DiscoveryResult', 'Optimum', 'same_point'],
    'settings': ['DiscoverySettings'],
})
