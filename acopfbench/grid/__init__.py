"""Networks in and out: the MATPOWER reader and writer (no eval), the per-unit :class:`Network`,
its validation, single outages (N-1: which element may be taken out, the network without it), and
the bundled cases with their name registry.

May import: ``core``.  Public names (imported on first use): see :data:`__all__`.
"""

from acopfbench.core.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    'matpower': ['MatpowerCase', 'read_case', 'write_case'],
    'network': ['Network', 'read_network', 'from_case'],
    'outage': ['Outage', 'eligible_branches', 'eligible_generators', 'without'],
    'cases': ['load_case', 'ALIASES'],
})
