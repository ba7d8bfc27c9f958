"""Formulations and solves (CasADi/IPOPT): the ACOPF (eq. 1), the partial Lagrangian (eq. 2), the
Newton-Raphson power flow, and the starts IPOPT is given.

May import: ``core``, ``grid``.  Public names (imported on first use): see :data:`__all__`.
"""

from acopfbench.core.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    'acopf': ['ACOPF', 'SolveResult', 'lmp_mwh'],
    'lagrangian': ['PartialLagrangian', 'make_lagrangian'],
    'powerflow': ['PowerFlow', 'solve_power_flow'],
    'start': ['Start', 'StartError', 'flat_start', 'default_start', 'random_start', 'primal_start', 'warm_start'],
})
