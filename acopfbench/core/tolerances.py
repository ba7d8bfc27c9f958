"""Every numerical tolerance that decides a label, a metric or a verdict, named once.

Solver tolerances (IPOPT's ``tol``, ``constr_viol_tol``) live with the option sets in
:mod:`acopfbench.opf.acopf`; these are the project's own thresholds on what those solves return.
"""

from __future__ import annotations

#: Largest constraint or bound violation (p.u.) an ACOPF result may have and still count as a solution.
FEASIBILITY_TOL = 1e-5

#: Largest violation (p.u.) of V, Qg, slack Pg or line limits after the Baker baseline's power flow
#: for a prediction to count as feasible (``feasible_rate``).
PF_FEASIBILITY_TOL = 1e-4

#: A final solve "reaches the global" when its cost is within this relative distance of the global label.
GLOBAL_RTOL = 1e-4

#: ``gap = (f_global - lower_bound) / f_global <= CERTIFIED_GAP`` certifies a label as globally optimal.
CERTIFIED_GAP = 1e-4

#: Two KKT points are the same when their objectives agree to this relative tolerance ...
SAME_POINT_OBJ_RTOL = 1e-6
#: ... and their voltage magnitudes and angles to this absolute one (p.u., rad).
SAME_POINT_V_ATOL = 1e-3

#: A cost counts as improved (relabelling, the iterative method's rounds) when it falls by more
#: than this relative amount.
IMPROVEMENT_RTOL = 1e-6
