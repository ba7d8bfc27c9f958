"""Rigorous lower bounds on the ACOPF: conic relaxations solved by Clarabel, bounds proved from a dual point.

:mod:`acopfbench.certify.relaxation` solves Jabr's SOC relaxation with IPOPT and takes the cost of IPOPT's
primal point as the bound; that point is only approximately optimal (and approximately feasible),
so its cost is not a proof.  This module proves its bound by weak duality from a dual point, in
exact arithmetic, so that neither the solver's tolerances nor floating-point rounding can make it
invalid.

**The relaxations.**  Variables ``x = [w (n_bus), wr (n_edge), wi (n_edge), pg (n_gen), qg (n_gen)]``
(p.u.), with ``w_i`` standing for ``vm_i^2`` and ``wr_e + j wi_e`` for ``V_i conj(V_j)`` on an edge
``e = (i, j)``.  The edges are the bus pairs of the branches (:func:`acopfbench.certify.wspace.bus_pairs`)
and, for the SDP relaxation, the fill-in edges of a chordal extension.  Constraints, in the form
``s = b - A x in K`` (Clarabel's standard form):

* power balance at every bus, linear in ``x`` (zero cone; the W-space flows of
  :mod:`acopfbench.certify.relaxation`);
* thermal limits ``||(pf, qf)|| <= rate_a`` and ``||(pt, qt)|| <= rate_a`` where rate_a is finite
  (second-order cones);
* the angle half-planes and lifted nonlinear cuts of :mod:`acopfbench.certify.relaxation` (non-negative
  orthant), each loosened by a floating-point margin (below);
* ``kind="soc"``: Jabr's rotated cone ``wr^2 + wi^2 <= w_i w_j`` on every bus pair, written as
  ``||(w_i - w_j, 2 wr, 2 wi)|| <= w_i + w_j`` -- the same relaxation as
  :class:`acopfbench.certify.relaxation.SOCRelaxation` (PowerModels' SOCWR);
* ``kind="sdp"``: the SDP relaxation (Lavaei and Low, "Zero duality gap in optimal power flow",
  IEEE Trans. Power Systems 27(1), 2012) in the chordal decomposition of Jabr ("Exploiting sparsity
  in SDP relaxations of the OPF problem", IEEE Trans. Power Systems 27(2), 2012) and Molzahn et al.
  (IEEE Trans. Power Systems 28(4), 2013): for every maximal clique ``C`` of a chordal extension of
  the network graph (minimum-degree elimination, :func:`chordal_cliques`), the Hermitian matrix
  ``W_C`` is positive semidefinite, imposed as its real form ``[[Re W_C, -Im W_C], [Im W_C, Re W_C]]``
  in a PSD cone.  By Grone et al.'s theorem this is the full SDP relaxation ``W >= 0``; its 2 x 2
  minors on the branches are the SOC constraints, so it is at least as tight;
* the box ``l <= x <= u``: ``w`` in ``[vmin^2, vmax^2]``, ``wr, wi`` within PowerModels' voltage
  product bounds (:func:`acopfbench.certify.wspace.voltage_product_bounds`; ``+-vmax_i vmax_j`` on a
  fill-in edge), ``pg``, ``qg`` within their limits.  An infinite side (none in the shipped
  cases) gives no bound (``-inf``) unless the residual of its variable is exactly 0.

The objective is the generation cost ``c0 + c1' pg + sum c2 pg^2`` ($/h), convex.

**The proof (weak duality with a box).**  Every lifted AC point ``x_AC`` (``w = vm^2``,
``wr + j wi = V_i conj(V_j)``) of an ACOPF-feasible state satisfies every constraint above
(``W_C = V_C V_C^H`` is PSD of rank one, the cones hold with equality) and lies in the box.  For any
``z`` in the dual cone ``K*`` (free on the balance rows, ``>= 0`` on the half-planes, in the SOC on
the cones, PSD on the PSD blocks), ``z' s >= 0`` on feasible points, so

    L(x; z) = f(x) - z' (b - A x)   satisfies   L(x_AC; z) <= f(x_AC),

and therefore

    f_lower(z) = min_{l <= x <= u} L(x; z) = c0 - b' z + sum_j min_{l_j <= x_j <= u_j} (c2_j x_j^2 + r_j x_j),
    r = c1 + A' z,

is at most the cost of every ACOPF-feasible point, whatever ``z`` is, and in particular at most the
global optimum.  No dual feasibility ``A' z + c = 0`` is needed: its residual ``r`` (what an
interior-point solver leaves, ~1e-8) is paid for by the box, through the terms ``r_j x_j``, each
minimised exactly.  The solver's dual point is only made to lie in ``K*`` exactly: negative
orthant entries are set to 0, a second-order cone's first entry is raised to at least the norm of
the rest (checked exactly), and a PSD block's matrix ``Z`` is replaced by ``L L'`` where ``L`` is
the floating-point Cholesky factor of ``Z + delta I`` (``delta`` just large enough for it to
succeed), a matrix PSD by construction.  The multipliers of the box rows are dropped: the exact
minimisation over the box is at least as good.

**Exactness.**  Every finite double is a dyadic rational, ``m 2^-k``.  ``r``, ``b' z`` and the
box minima are computed exactly in Python's unbounded integers (each array scaled by a power of
two), ``L L'`` too, the quadratic minima ``-r_j^2 / (4 c2_j)`` in :class:`fractions.Fraction`;
only the final sum is rounded, downwards.  The constraint data are the doubles of
:class:`~acopfbench.grid.network.Network` (admittances per branch, as the ACOPF uses them; never a
rounded sum of them: a bus's balance row is the unsummed list of its branches' terms), so the
bound is a bound on the ACOPF with exactly those data.  The only coefficients that are not data
are the cuts' (sines, cosines, products of bounds) and the box bounds derived from them; each is
loosened by a margin that covers its rounding error: ``64 u (sum_k M_k max|x_k| + M_b)`` on a
cut, ``M`` the product of the magnitudes each coefficient is computed from (``|sin|, |cos| <= 1``,
voltage bounds), so that a coefficient rounding to nearly 0 is covered too (``u = 2^-53``; each
coefficient takes fewer than ten roundings and one libm call of at most a few ulp, on arguments
that carry one rounding), ``64 u vmax_i vmax_j`` on a voltage-product bound, ``4 u vmax^2`` on ``w``.
Each margin is ~1e-13 p.u. or less, so the bound moves by a negligible amount.

What the bound does not prove: that the global *label* is feasible.  ``gap = (f_global -
f_lower) / f_global`` (:func:`acopfbench.certify.relaxation.optimality_gap`) bounds how far the label is
above every feasible point; the label itself is IPOPT's point, feasible to its tolerance
(``constr_viol_tol`` 1e-6; a label counts with a violation up to
:data:`acopfbench.core.tolerances.FEASIBILITY_TOL`, 1e-5 p.u.).

Use (built once per network, solved per load)::

    rel = ConicRelaxation(net, kind="soc")     # or "sdp"
    res = rel.solve(pd, qd)                    # CertificateResult; res.lower_bound is rigorous
    certified = certify(f_global, res.lower_bound)   # gap <= CERTIFIED_GAP

    cert = Certifier(net)                      # SOC first, the SDP where SOC does not certify
    res, gap, certified = cert.certify(f_global, pd, qd)

**Layout.**  The programs are built in :mod:`acopfbench.certify.conic` (:class:`ConicRelaxation`) from the
blocks of :mod:`acopfbench.certify.cones`; the exact proof is :mod:`acopfbench.certify.proof`; this module holds
the verdicts (:func:`certify`, :func:`suboptimality`, :class:`Certifier`).
"""

from __future__ import annotations

import numpy as np

from acopfbench.certify.conic import CertificateResult, ConicRelaxation, relaxation_settings
from acopfbench.core.errors import CertificateError
from acopfbench.grid.network import Network
# ``gap <= CERTIFIED_GAP`` certifies a label as globally optimal (the dataset's threshold)
from acopfbench.core.tolerances import CERTIFIED_GAP


def certify(f_global: float, lower_bound: float, tol: float = CERTIFIED_GAP) -> bool:
    """True when ``(f_global - lower_bound) / f_global <= tol`` (both finite)."""
    if not (np.isfinite(f_global) and np.isfinite(lower_bound)):
        return False
    return (float(f_global) - float(lower_bound)) / float(f_global) <= tol


def suboptimality(f_label: float, f_global: float, lower_bound: float) -> tuple[float, float]:
    """How far a label of cost ``f_label`` is above the global optimum ``f*``, as a fraction of
    ``f*``: ``(at_least, at_most)``, ``at_least = (f_label - f_global) / f_global`` (``f*`` is at
    most the cost of the global label) and ``at_most = (f_label - lower_bound) / lower_bound``
    (``f*`` is at least the proved bound); both bounds on ``(f_label - f*) / f*`` for positive
    costs."""
    f = float(f_label)
    return (f - float(f_global)) / float(f_global), (f - float(lower_bound)) / float(lower_bound)


class Certifier:
    """Escalating certificates for one network: the relaxations ``kinds`` (built on first use) are
    tried in order for a load until one certifies the global label (``gap <= tol``); the result of
    the last one tried is returned, so a label that no relaxation certifies carries the tightest
    bound's gap.  The default ``("soc", "sdp")`` certifies case22loop by SOC (0.001 s) and case39,
    case118mod by the chordal SDP (0.07 s, 0.36 s a load; benchmarks/RESULTS_certificate.md)."""

    def __init__(self, net: Network, kinds=("soc", "sdp"), tol: float = CERTIFIED_GAP, settings: dict | None = None):
        for k in kinds:
            relaxation_settings(k, None)
        if not kinds:
            raise CertificateError("Certifier needs at least one relaxation kind")
        self.net, self.kinds, self.tol, self.settings_override = net, tuple(kinds), float(tol), settings
        self.relaxations: dict[str, ConicRelaxation] = {}

    def relaxation(self, kind: str) -> "ConicRelaxation":
        if kind not in self.relaxations:
            self.relaxations[kind] = ConicRelaxation(self.net, kind, self.settings_override)
        return self.relaxations[kind]

    def settings(self) -> dict:
        return {"kinds": list(self.kinds), "tol": self.tol,
                "relaxations": [relaxation_settings(k, self.settings_override) for k in self.kinds]}

    def certify(self, f_global: float, pd=None, qd=None) -> tuple[CertificateResult, float, bool]:
        """``(result, gap, certified)`` for the global label of cost ``f_global`` ($/h) at loads
        (pd, qd); ``gap`` is NaN when no bound was proved or ``f_global`` is NaN (then only the
        first relaxation is solved: there is no label to certify, the bound is still recorded)."""
        res, gap = None, float("nan")
        for kind in (self.kinds if np.isfinite(f_global) else self.kinds[:1]):
            res = self.relaxation(kind).solve(pd, qd)
            gap = ((float(f_global) - res.lower_bound) / float(f_global)
                   if res.success and np.isfinite(f_global) else float("nan"))
            if np.isfinite(gap) and gap <= self.tol:
                return res, gap, True
        return res, gap, False

