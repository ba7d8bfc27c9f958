"""Convex relaxations and rigorous lower bounds: the SOC relaxation, the chordal SDP and SOC conic
relaxations (Clarabel) with their exact dual proofs, and the certificate a dataset records.

May import: ``core``, ``grid``, ``opf``.  Public names (imported on first use): see :data:`__all__`.
"""

from acopfbench.core.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    'certificate': ['Certifier', 'certify', 'suboptimality'],
    'relaxation': ['SOCRelaxation'],
    'conic': ['ConicRelaxation', 'CertificateResult'],
    'global_opt': ['global_bound', 'GlobalResult'],
})
