"""Rigorous lower bounds on the ACOPF: conic relaxations solved by Clarabel, bounds proved from a dual point.

:mod:`acopfbench.relaxation` solves Jabr's SOC relaxation with IPOPT and takes the cost of IPOPT's
primal point as the bound; that point is only approximately optimal (and approximately feasible),
so its cost is not a proof.  This module proves its bound by weak duality from a dual point, in
exact arithmetic, so that neither the solver's tolerances nor floating-point rounding can make it
invalid.

**The relaxations.**  Variables ``x = [w (n_bus), wr (n_edge), wi (n_edge), pg (n_gen), qg (n_gen)]``
(p.u.), with ``w_i`` standing for ``vm_i^2`` and ``wr_e + j wi_e`` for ``V_i conj(V_j)`` on an edge
``e = (i, j)``.  The edges are the bus pairs of the branches (:func:`acopfbench.relaxation.bus_pairs`)
and, for the SDP relaxation, the fill-in edges of a chordal extension.  Constraints, in the form
``s = b - A x in K`` (Clarabel's standard form):

* power balance at every bus, linear in ``x`` (zero cone; the W-space flows of
  :mod:`acopfbench.relaxation`);
* thermal limits ``||(pf, qf)|| <= rate_a`` and ``||(pt, qt)|| <= rate_a`` where rate_a is finite
  (second-order cones);
* the angle half-planes and lifted nonlinear cuts of :mod:`acopfbench.relaxation` (non-negative
  orthant), each loosened by a floating-point margin (below);
* ``kind="soc"``: Jabr's rotated cone ``wr^2 + wi^2 <= w_i w_j`` on every bus pair, written as
  ``||(w_i - w_j, 2 wr, 2 wi)|| <= w_i + w_j`` -- the same relaxation as
  :class:`acopfbench.relaxation.SOCRelaxation` (PowerModels' SOCWR);
* ``kind="sdp"``: the SDP relaxation (Lavaei and Low, "Zero duality gap in optimal power flow",
  IEEE Trans. Power Systems 27(1), 2012) in the chordal decomposition of Jabr ("Exploiting sparsity
  in SDP relaxations of the OPF problem", IEEE Trans. Power Systems 27(2), 2012) and Molzahn et al.
  (IEEE Trans. Power Systems 28(4), 2013): for every maximal clique ``C`` of a chordal extension of
  the network graph (minimum-degree elimination, :func:`chordal_cliques`), the Hermitian matrix
  ``W_C`` is positive semidefinite, imposed as its real form ``[[Re W_C, -Im W_C], [Im W_C, Re W_C]]``
  in a PSD cone.  By Grone et al.'s theorem this is the full SDP relaxation ``W >= 0``; its 2 x 2
  minors on the branches are the SOC constraints, so it is at least as tight;
* the box ``l <= x <= u``: ``w`` in ``[vmin^2, vmax^2]``, ``wr, wi`` within PowerModels' voltage
  product bounds (:func:`acopfbench.relaxation.voltage_product_bounds`; ``+-vmax_i vmax_j`` on a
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
:class:`~acopfbench.network.Network` (admittances per branch, as the ACOPF uses them; never a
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
f_lower) / f_global`` (:func:`acopfbench.relaxation.optimality_gap`) bounds how far the label is
above every feasible point; the label itself is IPOPT's point, feasible to its tolerance (1e-6
p.u. violation at most, :data:`acopfbench.acopf.FEASIBILITY_TOL`).

Use (built once per network, solved per load)::

    rel = ConicRelaxation(net, kind="soc")     # or "sdp"
    res = rel.solve(pd, qd)                    # CertificateResult; res.lower_bound is rigorous
    certified = certify(f_global, res.lower_bound)   # gap <= CERTIFIED_GAP

    cert = Certifier(net)                      # SOC first, the SDP where SOC does not certify
    res, gap, certified = cert.certify(f_global, pd, qd)
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np
import scipy.sparse as sp

from .errors import CertificateError
from .network import Network
from .wspace import bus_pairs, check_convex_cost, pair_angle_limits, voltage_product_bounds

#: ``gap <= CERTIFIED_GAP`` certifies a label as globally optimal (the dataset's threshold).
from .tolerances import CERTIFIED_GAP  # noqa: E402,F401  (re-exported)

#: Version of the relaxations and of the proof; part of :meth:`ConicRelaxation.settings` (a dataset
#: key should include it so that a change relabels the certificates).
CERTIFICATE_VERSION = 1

#: Clarabel settings of every solve unless overridden (logged with every result).  The objective
#: is divided by the mean |c1| (costs are 1e3..1e5 $/h per p.u.) before Clarabel sees it.  Without
#: Clarabel's equilibration the SDP bounds are tighter (proved gap on case118mod 1.8e-6 against
#: 2.1e-5, on case39 5.0e-5 against 8.1e-5, same iterations within 30 %); the tolerances 1e-9 are
#: the tightest at which the SOC solves still end "Solved" on case39 and case118mod.
DEFAULT_CLARABEL_SETTINGS: dict = {
    "verbose": False,
    "max_iter": 200,
    "tol_gap_abs": 1e-9,
    "tol_gap_rel": 1e-9,
    "tol_feas": 1e-9,
    "max_threads": 1,
    "equilibrate_enable": False,
}

KINDS = ("soc", "sdp")
_U = 2.0 ** -53  # unit roundoff of IEEE double


# ------------------------------------------------------------------------------------------------
# Exact arithmetic on doubles
# ------------------------------------------------------------------------------------------------

def _dyadic(a) -> tuple[np.ndarray, int]:
    """``(N, k)`` with ``a = N / 2^k`` exactly: ``N`` an object array of Python ints, one shared
    exponent ``k >= 0`` (the smallest that makes every entry an integer)."""
    a = np.asarray(a, dtype=float).ravel()
    if not np.all(np.isfinite(a)):
        raise ValueError("exact arithmetic needs finite doubles")
    m, e = np.frexp(a)
    nz = a != 0
    k = max(0, int(np.max(53 - e[nz]))) if nz.any() else 0
    mant = (m * 2.0 ** 53).astype(np.int64)  # exact: |m| < 1 has 53 significant bits
    shift = (e.astype(np.int64) - 53 + k).tolist()
    n = np.empty(len(a), dtype=object)
    n[:] = [int(q) << s if q else 0 for q, s in zip(mant.tolist(), shift)]
    return n, k


def _scale(n: np.ndarray, k: int, k_to: int) -> np.ndarray:
    """``n / 2^k`` re-expressed over ``2^k_to`` (``k_to >= k``)."""
    return n * (1 << (k_to - k)) if k_to > k else n


def _floor_float(q: Fraction) -> float:
    """The largest double not above the rational ``q``."""
    f = float(q)
    while Fraction(f) > q:
        f = math.nextafter(f, -math.inf)
    return f


def _ceil_float(q: Fraction) -> float:
    f = float(q)
    while Fraction(f) < q:
        f = math.nextafter(f, math.inf)
    return f


# ------------------------------------------------------------------------------------------------
# Chordal extension
# ------------------------------------------------------------------------------------------------

def chordal_cliques(n: int, edges) -> tuple[list[list[int]], list[tuple[int, int]]]:
    """Maximal cliques of a chordal extension of the graph on ``n`` vertices with ``edges`` (pairs
    of vertex indices), by minimum-degree elimination; returns ``(cliques, fill_edges)``, each
    clique a sorted list of vertices, the fill edges as ``(i, j)`` with ``i < j``."""
    adj = [set() for _ in range(n)]
    for i, j in edges:
        if i != j:
            adj[i].add(j)
            adj[j].add(i)
    orig = {(min(i, j), max(i, j)) for i, j in edges if i != j}
    alive = set(range(n))
    cand: list[frozenset] = []
    fill: set[tuple[int, int]] = set()
    while alive:
        v = min(alive, key=lambda u: (len(adj[u]), u))
        nb = sorted(adj[v])
        cand.append(frozenset([v, *nb]))
        for a in range(len(nb)):
            for b in range(a + 1, len(nb)):
                p, q = nb[a], nb[b]
                if q not in adj[p]:
                    adj[p].add(q)
                    adj[q].add(p)
                    if (p, q) not in orig:
                        fill.add((p, q))
        for u in nb:
            adj[u].discard(v)
        alive.discard(v)
        adj[v] = set()
    cand.sort(key=len, reverse=True)
    cliques: list[frozenset] = []
    for c in cand:
        if not any(c <= d for d in cliques):
            cliques.append(c)
    return [sorted(c) for c in cliques], sorted(fill)


# ------------------------------------------------------------------------------------------------
# The conic program
# ------------------------------------------------------------------------------------------------

@dataclass
class _Block:
    """Rows of ``s = b - A x`` in one cone: ``kind`` zero | nonneg | soc | psd (``dim`` the cone's
    dimension; for psd the matrix order).  ``A`` as unsummed triplets (row within the block, column,
    value); for psd the rows are the full ``dim x dim`` matrix entries ``a * dim + b`` (both
    triangles), coefficients exact (+-1)."""

    kind: str
    dim: int
    rows: np.ndarray
    cols: np.ndarray
    vals: np.ndarray
    b: np.ndarray  # (n_rows,) constant part; balance rows get the loads at solve time
    name: str = ""


@dataclass
class CertificateResult:
    """One rigorous lower bound.

    ``lower_bound`` ($/h) is proved from the dual point (NaN when no finite bound could be proved,
    e.g. Clarabel returned no usable dual); ``solver_dual_objective`` and ``solver_objective`` are
    Clarabel's own dual and primal objectives ($/h), for comparison (neither is a proof);
    ``bound_loss = solver_dual_objective - lower_bound`` is what making the bound rigorous cost.
    ``solve_time_s`` is Clarabel's own time, ``verify_time_s`` the exact evaluation's."""

    kind: str
    status: str
    success: bool
    lower_bound: float
    solver_objective: float
    solver_dual_objective: float
    iterations: int
    solve_time_s: float
    verify_time_s: float
    build_time_s: float
    settings: dict
    case: str = ""
    max_clique: int = 2
    n_cones: int = 0
    bound_loss: float = float("nan")
    pg: np.ndarray = field(repr=False, default=None)

    def summary(self) -> dict:
        return {"case": self.case, "kind": self.kind, "status": self.status, "success": self.success,
                "lower_bound": self.lower_bound, "solver_objective": self.solver_objective,
                "solver_dual_objective": self.solver_dual_objective, "bound_loss": self.bound_loss,
                "iterations": self.iterations, "solve_time_s": self.solve_time_s,
                "verify_time_s": self.verify_time_s, "build_time_s": self.build_time_s,
                "max_clique": self.max_clique, "n_cones": self.n_cones}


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


def relaxation_settings(kind: str, settings: dict | None = None) -> dict:
    """What determines a bound of relaxation ``kind`` (for a dataset key), without building it:
    the kind, :data:`CERTIFICATE_VERSION` and the Clarabel settings."""
    if kind not in KINDS:
        raise CertificateError(f"unknown relaxation kind {kind!r}; valid: {', '.join(KINDS)}")
    return {"kind": f"{kind}_conic_dual", "version": CERTIFICATE_VERSION,
            "clarabel": {**DEFAULT_CLARABEL_SETTINGS, **(settings or {})}}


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


class ConicRelaxation:
    """A conic relaxation (``kind`` "soc" or "sdp") of one network, built once; :meth:`solve`
    solves it with Clarabel for given loads and proves a lower bound from the dual.

    ``settings`` are Clarabel settings on top of :data:`DEFAULT_CLARABEL_SETTINGS`."""

    def __init__(self, net: Network, kind: str = "soc", settings: dict | None = None):
        import clarabel  # noqa: F401  (fail at construction, not at the first solve)

        t0 = time.perf_counter()
        if kind not in KINDS:
            raise CertificateError(f"unknown relaxation kind {kind!r}; valid: {', '.join(KINDS)}")
        check_convex_cost(net)
        self.net, self.kind = net, kind
        self.clarabel_settings = dict(DEFAULT_CLARABEL_SETTINGS)
        for k, v in (settings or {}).items():
            if k not in dir(clarabel.DefaultSettings()):
                raise CertificateError(f"unknown Clarabel setting {k!r} for ConicRelaxation(settings=...)")
            self.clarabel_settings[k] = v
        nb, ng, nl = net.n_bus, net.n_gen, net.n_branch
        pf_, pt_, bpair, bsign = bus_pairs(net)
        npair = len(pf_)
        if kind == "sdp":
            self.cliques, fill = chordal_cliques(nb, list(zip(pf_.tolist(), pt_.tolist())))
        else:
            self.cliques, fill = [], []
        ef = np.r_[pf_, np.array([f for f, _ in fill], dtype=int)]
        et = np.r_[pt_, np.array([t for _, t in fill], dtype=int)]
        ne = len(ef)
        self.edge_f, self.edge_t, self.n_pair, self.n_edge = ef, et, npair, ne
        self.i_w = slice(0, nb)
        self.i_wr = slice(nb, nb + ne)
        self.i_wi = slice(nb + ne, nb + 2 * ne)
        self.i_pg = slice(nb + 2 * ne, nb + 2 * ne + ng)
        self.i_qg = slice(nb + 2 * ne + ng, nb + 2 * ne + 2 * ng)
        self.nx = nx = nb + 2 * ne + 2 * ng
        col_wr, col_wi = nb + bpair, nb + ne + bpair

        # --- branch flows as unsummed triplets: each is (cols (nl, 3), vals (nl, 3)) ----------
        yff, yft, ytf, ytt = net.branch_admittances()
        s = bsign.astype(float)
        cols_f = np.c_[net.f_bus, col_wr, col_wi]
        cols_t = np.c_[net.t_bus, col_wr, col_wi]
        flows = {
            "pf": (cols_f, np.c_[yff.real, yft.real, s * yft.imag]),
            "qf": (cols_f, np.c_[-yff.imag, -yft.imag, s * yft.real]),
            "pt": (cols_t, np.c_[ytt.real, ytf.real, -s * ytf.imag]),
            "qt": (cols_t, np.c_[-ytt.imag, -ytf.imag, -s * ytf.real]),
        }
        self._flows = flows

        # --- box ------------------------------------------------------------------------------
        vmin, vmax = net.vmin, net.vmax
        lo, hi = pair_angle_limits(net, bpair, bsign, npair)
        wr_min, wr_max, wi_min, wi_max = voltage_product_bounds(vmin[pf_], vmax[pf_], vmin[pt_], vmax[pt_], lo, hi)
        vv_fill = vmax[ef[npair:]] * vmax[et[npair:]]
        marg = 64 * _U * vmax[ef] * vmax[et]
        wr_min, wr_max = np.r_[wr_min, -vv_fill] - marg, np.r_[wr_max, vv_fill] + marg
        wi_min, wi_max = np.r_[wi_min, -vv_fill] - marg, np.r_[wi_max, vv_fill] + marg
        self.lb = np.r_[vmin ** 2 * (1 - 4 * _U), wr_min, wi_min, net.pmin, net.qmin]
        self.ub = np.r_[vmax ** 2 * (1 + 4 * _U), wr_max, wi_max, net.pmax, net.qmax]
        if np.any(self.lb > self.ub):
            j = int(np.flatnonzero(self.lb > self.ub)[0])
            raise CertificateError(f"{net.name}: variable {j} of the relaxation has lower bound {self.lb[j]} "
                                   f"above its upper bound {self.ub[j]}")
        xmax = np.maximum(np.abs(self.lb), np.abs(self.ub))

        blocks: list[_Block] = []
        # --- power balance (zero cone): A x = b with A = flows + shunt - generation, b = -pd ----
        for which, fl, tl, shunt, gen in (("P", "pf", "pt", net.gs, self.i_pg), ("Q", "qf", "qt", -net.bs, self.i_qg)):
            (cf_, vf_), (ct_, vt_) = flows[fl], flows[tl]
            rows = np.r_[np.repeat(net.f_bus, 3), np.repeat(net.t_bus, 3), np.arange(nb), net.gen_bus]
            cols = np.r_[cf_.ravel(), ct_.ravel(), np.arange(nb), gen.start + np.arange(ng)]
            vals = np.r_[vf_.ravel(), vt_.ravel(), shunt, -np.ones(ng)]
            keep = vals != 0
            blocks.append(_Block("zero", nb, rows[keep], cols[keep], vals[keep], np.zeros(nb), f"balance_{which}"))
        self.n_balance = 2 * nb

        # --- linear cuts (non-negative orthant): s = coef' x + c0 + margin >= 0 ------------------
        cut_rows, cut_cols, cut_vals, cut_b = [], [], [], []

        def add_cut(cols, vals, const, mags, mag_const):
            """One cut ``sum vals x[cols] + const >= 0``, loosened by its rounding margin.  ``mags``
            and ``mag_const`` bound the magnitudes of the factors each coefficient is computed
            from (|sin|, |cos| <= 1), so the margin covers a coefficient that rounds to ~0 too."""
            cols, vals = np.asarray(cols, int), np.asarray(vals, float)
            margin = 64 * _U * (np.sum(np.asarray(mags, float) * xmax[cols]) + abs(mag_const))
            r = len(cut_b)
            cut_rows.extend([r] * len(cols))
            cut_cols.extend(cols.tolist())
            cut_vals.extend((-vals).tolist())  # s = b - A x
            cut_b.append(const + margin)

        ang = np.flatnonzero(np.isfinite(lo) & np.isfinite(hi) & (hi - lo <= np.pi))
        for p in ang.tolist():
            cr, ci = nb + p, nb + ne + p
            add_cut([cr, ci], [np.sin(hi[p]), -np.cos(hi[p])], 0.0, [1.0, 1.0], 0.0)
            add_cut([cr, ci], [-np.sin(lo[p]), np.cos(lo[p])], 0.0, [1.0, 1.0], 0.0)
        lnc = np.flatnonzero(np.isfinite(lo) & np.isfinite(hi) & (lo >= -np.pi / 2) & (hi <= np.pi / 2) & (lo < hi))
        for p in lnc.tolist():
            i, j = int(pf_[p]), int(pt_[p])
            vf_lb, vf_ub, vt_lb, vt_ub = vmin[i], vmax[i], vmin[j], vmax[j]
            phi, d = 0.5 * (hi[p] + lo[p]), 0.5 * (hi[p] - lo[p])
            sfv, stv = vf_lb + vf_ub, vt_lb + vt_ub
            cr, ci = nb + p, nb + ne + p
            pr, pi_ = sfv * stv * np.cos(phi), sfv * stv * np.sin(phi)
            b1 = vf_ub * vt_ub * np.cos(d) * (vf_lb * vt_lb - vf_ub * vt_ub)
            b2 = -vf_lb * vt_lb * np.cos(d) * (vf_lb * vt_lb - vf_ub * vt_ub)
            spread = vf_lb * vt_lb + vf_ub * vt_ub
            add_cut([cr, ci, i, j], [pr, pi_, -vt_ub * np.cos(d) * stv, -vf_ub * np.cos(d) * sfv], -b1,
                    [sfv * stv, sfv * stv, vt_ub * stv, vf_ub * sfv], vf_ub * vt_ub * spread)
            add_cut([cr, ci, i, j], [pr, pi_, -vt_lb * np.cos(d) * stv, -vf_lb * np.cos(d) * sfv], -b2,
                    [sfv * stv, sfv * stv, vt_lb * stv, vf_lb * sfv], vf_lb * vt_lb * spread)
        self.n_ang, self.n_lnc = len(ang), len(lnc)
        if cut_b:
            blocks.append(_Block("nonneg", len(cut_b), np.array(cut_rows), np.array(cut_cols),
                                 np.array(cut_vals), np.array(cut_b), "cuts"))

        # --- thermal limits (SOC): (rate, pf, qf): A rows (0, -a_pf, -a_qf), b = (rate, 0, 0) ----
        self.lim = np.flatnonzero(net.has_flow_limits)
        for l in self.lim.tolist():
            for p_, q_ in (("pf", "qf"), ("pt", "qt")):
                (cp, vp), (cq, vq) = flows[p_], flows[q_]
                rows = np.r_[np.ones(3, int), np.full(3, 2)]
                cols = np.r_[cp[l], cq[l]]
                vals = -np.r_[vp[l], vq[l]]
                keep = vals != 0
                blocks.append(_Block("soc", 3, rows[keep], cols[keep], vals[keep],
                                     np.array([net.rate_a[l], 0.0, 0.0]), f"thermal_{p_}{l}"))

        # --- the voltage-product cones ----------------------------------------------------------
        if kind == "soc":
            # (w_i + w_j, w_i - w_j, 2 wr, 2 wi) in SOC; A = -coefficients
            for p in range(npair):
                i, j = int(pf_[p]), int(pt_[p])
                rows = np.array([0, 0, 1, 1, 2, 3])
                cols = np.array([i, j, i, j, nb + p, nb + ne + p])
                vals = -np.array([1.0, 1.0, 1.0, -1.0, 2.0, 2.0])
                blocks.append(_Block("soc", 4, rows, cols, vals, np.zeros(4), f"jabr{p}"))
        else:
            edge_index = {}
            for e, (i, j) in enumerate(zip(ef.tolist(), et.tolist())):
                edge_index[(i, j)] = (e, 1.0)
                edge_index.setdefault((j, i), (e, -1.0))
            for c in self.cliques:
                blocks.append(self._psd_block(c, edge_index))
        self.blocks = blocks
        self.max_clique = max((len(c) for c in self.cliques), default=2)

        # --- objective ----------------------------------------------------------------------------
        coef = net.cost
        #: the generators' constant costs, summed exactly in the proof (``c0`` is their float sum)
        self.c0_terms = np.asarray(coef[:, 0], float) if coef.shape[1] > 0 else np.zeros(0)
        self.c0 = float(np.sum(self.c0_terms))
        self.c1 = np.zeros(nx)
        self.c2 = np.zeros(nx)
        if coef.shape[1] > 1:
            self.c1[self.i_pg] = coef[:, 1]
        if coef.shape[1] > 2:
            self.c2[self.i_pg] = coef[:, 2]
        self.cost_scale = float(np.mean(np.abs(coef[:, 1]))) if coef.shape[1] > 1 else 1.0
        if not np.isfinite(self.cost_scale) or self.cost_scale <= 0:
            self.cost_scale = 1.0
        self._assemble()
        self.build_time_s = time.perf_counter() - t0

    # --- construction helpers ---------------------------------------------------------------------
    def _psd_block(self, clique, edge_index) -> _Block:
        """The real form ``M = [[R, -S], [S, R]]`` (order 2m) of ``W_C`` for the clique ``C``
        (m buses): ``R_aa = w``, ``R_ab = wr_ab``, ``S_ab = wi_ab = -S_ba``; rows are full-matrix
        entries ``row * 2m + col``, with s = M(x), so A = -coefficients and b = 0."""
        m = len(clique)
        n2 = 2 * m
        nb, ne = self.net.n_bus, self.n_edge
        ent, cols, vals = [], [], []

        def put(r, c, col, v):
            ent.append(r * n2 + c)
            cols.append(col)
            vals.append(-v)

        for a, i in enumerate(clique):
            put(a, a, i, 1.0)
            put(m + a, m + a, i, 1.0)
            for bb in range(a + 1, m):
                j = clique[bb]
                e, sign = edge_index[(i, j)]  # W_ij = wr_e + j sign wi_e
                cr, ci = nb + e, nb + ne + e
                for r, c in ((a, bb), (bb, a), (m + a, m + bb), (m + bb, m + a)):
                    put(r, c, cr, 1.0)
                # S_ab = sign wi at (m+a, b) and (b, m+a); -S_ab at (a, m+b) and (m+b, a)
                for r, c in ((m + a, bb), (bb, m + a)):
                    put(r, c, ci, sign)
                for r, c in ((a, m + bb), (m + bb, a)):
                    put(r, c, ci, -sign)
        return _Block("psd", n2, np.array(ent), np.array(cols), np.array(vals), np.zeros(n2 * n2),
                      f"clique{clique[0]}")

    def _assemble(self) -> None:
        """Clarabel's data: stacked ``A`` (psd blocks in scaled upper-triangle form), the cones,
        the box as non-negative rows, and the row offsets of every block."""
        import clarabel

        rows, cols, vals, cones = [], [], [], []
        offset = 0
        self._offsets = []
        self._b_static = []
        for blk in self.blocks:
            if blk.kind == "psd":
                n = blk.dim
                r, c = np.divmod(blk.rows, n)
                up = r <= c
                tri = c[up] * (c[up] + 1) // 2 + r[up]
                scale = np.where(r[up] == c[up], 1.0, np.sqrt(2.0))
                rows.append(offset + tri)
                cols.append(blk.cols[up])
                vals.append(blk.vals[up] * scale)
                size = n * (n + 1) // 2
                self._b_static.append(np.zeros(size))
                cones.append(clarabel.PSDTriangleConeT(n))
            else:
                size = len(blk.b)
                rows.append(offset + blk.rows)
                cols.append(blk.cols)
                vals.append(blk.vals)
                self._b_static.append(blk.b.astype(float))
                cones.append({"zero": clarabel.ZeroConeT, "nonneg": clarabel.NonnegativeConeT,
                              "soc": clarabel.SecondOrderConeT}[blk.kind](size))
            self._offsets.append((offset, size))
            offset += size
        # box rows: x - lb >= 0 and ub - x >= 0 (finite sides only); multipliers dropped in the proof
        nx = self.nx
        fl, fu = np.flatnonzero(np.isfinite(self.lb)), np.flatnonzero(np.isfinite(self.ub))
        rows.append(offset + np.arange(len(fl)))
        cols.append(fl)
        vals.append(-np.ones(len(fl)))
        rows.append(offset + len(fl) + np.arange(len(fu)))
        cols.append(fu)
        vals.append(np.ones(len(fu)))
        self._b_static.append(np.r_[-self.lb[fl], self.ub[fu]])
        cones.append(clarabel.NonnegativeConeT(len(fl) + len(fu)))
        self._box_offset = offset
        offset += len(fl) + len(fu)
        self.n_rows = offset
        a = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(offset, nx))
        a.sum_duplicates()
        self._A = a
        self._cones = cones
        self._P = sp.csc_matrix(sp.diags(2.0 * self.c2 / self.cost_scale)).astype(float)
        self._P = sp.triu(self._P, format="csc")
        self._q = self.c1 / self.cost_scale
        self.n_cones = len(cones)

    def settings(self) -> dict:
        """What determines the bound (for a dataset key): kind, proof version, Clarabel settings."""
        return relaxation_settings(self.kind, self.clarabel_settings)

    def lift(self, vm, va, pg, qg) -> np.ndarray:
        """The point ``x`` an AC state maps to (vm p.u., va rad, pg, qg p.u.): ``w = vm^2``,
        ``wr + j wi = V_i conj(V_j)`` on every edge (fill-in edges included)."""
        vm, va = np.asarray(vm, float), np.asarray(va, float)
        i, j = self.edge_f, self.edge_t
        vv, d = vm[i] * vm[j], va[i] - va[j]
        return np.r_[vm ** 2, vv * np.cos(d), vv * np.sin(d), pg, qg].astype(float)

    def cone_violation(self, x, pd=None, qd=None) -> dict:
        """Largest violation (p.u. or p.u.^2) at ``x`` of each kind of constraint: ``zero``
        (power balance), ``nonneg`` (cuts), ``soc`` (thermal limits and Jabr's cones), ``psd``
        (``-lambda_min`` of the clique matrices) and ``box``."""
        pd, qd = self.net.check_loads(pd, qd)
        b_all = self._b(pd, qd)
        x = np.asarray(x, float)
        out = {"zero": 0.0, "nonneg": 0.0, "soc": 0.0, "psd": 0.0}
        for blk, (off, size) in zip(self.blocks, self._offsets):
            if blk.kind == "psd":
                s = np.zeros(blk.dim * blk.dim)
                np.add.at(s, blk.rows, -blk.vals * x[blk.cols])
                v = max(0.0, -float(np.linalg.eigvalsh(s.reshape(blk.dim, blk.dim))[0]))
            else:
                s = b_all[off:off + size].copy()
                np.add.at(s, blk.rows, -blk.vals * x[blk.cols])
                if blk.kind == "zero":
                    v = float(np.max(np.abs(s)))
                elif blk.kind == "nonneg":
                    v = max(0.0, -float(np.min(s)))
                else:
                    v = max(0.0, float(np.linalg.norm(s[1:]) - s[0]))
            out[blk.kind] = max(out[blk.kind], v)
        out["box"] = float(max(0.0, np.max(self.lb - x), np.max(x - self.ub)))
        return out

    def _b(self, pd, qd) -> np.ndarray:
        b = np.concatenate(self._b_static)
        nb = self.net.n_bus
        b[:nb] = -pd
        b[nb:2 * nb] = -qd
        return b

    # --- solve ----------------------------------------------------------------------------------
    def solve(self, pd=None, qd=None) -> CertificateResult:
        """Solve the relaxation for loads (pd, qd) (p.u., (n_bus,) each; nominal when None) and
        prove a lower bound from Clarabel's dual point (see the module docstring)."""
        import clarabel

        pd, qd = self.net.check_loads(pd, qd)
        b = self._b(pd, qd)
        st = clarabel.DefaultSettings()
        for k, v in self.clarabel_settings.items():
            setattr(st, k, v)
        solver = clarabel.DefaultSolver(self._P, self._q, self._A, b, self._cones, st)
        sol = solver.solve()
        status = str(sol.status)
        z = np.asarray(sol.z, float) * self.cost_scale
        x = np.asarray(sol.x, float)
        t0 = time.perf_counter()
        try:
            lb = self.prove(z, pd, qd)
        except (ValueError, np.linalg.LinAlgError, OverflowError):
            lb = float("nan")
        t_verify = time.perf_counter() - t0
        fx = self.c0 + float(self.c1 @ x + self.c2 @ (x * x)) if np.all(np.isfinite(x)) else float("nan")
        dual = self.c0 + self.cost_scale * float(sol.obj_val_dual)
        ok = bool(np.isfinite(lb))
        return CertificateResult(
            kind=self.kind, status=status, success=ok, lower_bound=lb if ok else float("nan"),
            solver_objective=fx, solver_dual_objective=dual, iterations=int(sol.iterations),
            solve_time_s=float(sol.solve_time), verify_time_s=t_verify, build_time_s=self.build_time_s,
            settings=self.settings(), case=self.net.name, max_clique=self.max_clique, n_cones=self.n_cones,
            bound_loss=dual - lb if ok else float("nan"), pg=x[self.i_pg],
        )

    # --- the proof --------------------------------------------------------------------------------
    def dual_in_cone(self, z) -> list[tuple[str, object]]:
        """Clarabel's dual ``z`` (stacked rows, $/h units) moved into the dual cone exactly, per
        block: ``("vec", float array)`` for zero/nonneg/soc blocks, ``("psd", (L, n))`` for a PSD
        block whose multiplier is ``L L'`` (exactly PSD).  The box rows are dropped."""
        out = []
        for blk, (off, size) in zip(self.blocks, self._offsets):
            zb = np.array(z[off:off + size], dtype=float)
            if not np.all(np.isfinite(zb)):
                raise ValueError(f"non-finite dual in block {blk.name}")
            if blk.kind == "zero":
                out.append(("vec", zb))
            elif blk.kind == "nonneg":
                out.append(("vec", np.maximum(zb, 0.0)))
            elif blk.kind == "soc":
                out.append(("vec", _into_soc(zb)))
            else:
                out.append(("psd", (_psd_factor(zb, blk.dim), blk.dim)))
        return out

    def prove(self, z, pd, qd) -> float:
        """The rigorous lower bound ``min_{l <= x <= u} L(x; z)`` ($/h) for a dual point ``z``
        (Clarabel's stacked row order, in $/h units), rounded down; ``-inf`` when the box is
        unbounded in a direction the residual pushes to.  Exact (module docstring)."""
        parts = self.dual_in_cone(z)
        b_all = self._b(pd, qd)
        # one dyadic representation of every block's dual, over a common exponent
        z_vals, z_rows_global, z_scale_parts = [], [], []
        row_base = 0
        a_rows, a_cols, a_vals, b_list = [], [], [], []
        for blk, (off, size), (what, val) in zip(self.blocks, self._offsets, parts):
            if what == "vec":
                n, k = _dyadic(val)
                z_scale_parts.append((n, k))
                a_rows.append(row_base + blk.rows)
                b_list.append(b_all[off:off + size])
                row_base += size
            else:
                lmat, dim = val
                ln, lk = _dyadic(lmat)
                lo = ln.reshape(dim, dim)
                zm = lo.dot(lo.T)  # exact: object ints; L L' over 2^(2 lk)
                z_scale_parts.append((zm.ravel(), 2 * lk))
                a_rows.append(row_base + blk.rows)
                b_list.append(np.zeros(dim * dim))  # b = 0 on psd rows
                row_base += dim * dim
            a_cols.append(blk.cols)
            a_vals.append(blk.vals)
        kz = max(k for _, k in z_scale_parts)
        zn = np.concatenate([_scale(n, k, kz) for n, k in z_scale_parts])
        rows = np.concatenate(a_rows)
        cols = np.concatenate(a_cols)
        an, ka = _dyadic(np.concatenate(a_vals))
        # r = c1 + A' z   over 2^kr
        prod = an * zn[rows]
        kr = max(ka + kz, _dyadic(self.c1)[1])
        r = np.empty(self.nx, dtype=object)
        r[:] = [0] * self.nx
        np.add.at(r, cols, _scale(prod, ka + kz, kr) if kr > ka + kz else prod)
        c1n, k1 = _dyadic(self.c1)
        r = r + _scale(c1n, k1, kr)
        # constant: c0 - b' z
        bn, kb = _dyadic(np.concatenate(b_list))
        bz = int(np.dot(bn, zn)) if len(bn) else 0
        total = sum((Fraction(float(c)) for c in self.c0_terms), Fraction(0)) - Fraction(bz, 1 << (kb + kz))
        # box minima of the linear terms (c2 == 0): min(r l, r u)
        lin = np.flatnonzero(self.c2 == 0)
        lo_n, kl = _dyadic(np.where(np.isfinite(self.lb), self.lb, 0.0))
        hi_n, ku = _dyadic(np.where(np.isfinite(self.ub), self.ub, 0.0))
        kbox = max(kl, ku)
        lo_n, hi_n = _scale(lo_n, kl, kbox), _scale(hi_n, ku, kbox)
        acc = 0
        for j in lin.tolist():
            rj = r[j]
            if rj == 0:
                continue
            if rj > 0:
                if not np.isfinite(self.lb[j]):
                    return -math.inf
                acc += rj * lo_n[j]
            else:
                if not np.isfinite(self.ub[j]):
                    return -math.inf
                acc += rj * hi_n[j]
        total += Fraction(acc, 1 << (kr + kbox))
        # quadratic terms: min over [l, u] of c2 x^2 + r x
        for j in np.flatnonzero(self.c2 != 0).tolist():
            a2 = Fraction(float(self.c2[j]))
            rj = Fraction(int(r[j]), 1 << kr)
            xs = -rj / (2 * a2)
            lo_j = Fraction(float(self.lb[j])) if np.isfinite(self.lb[j]) else None
            hi_j = Fraction(float(self.ub[j])) if np.isfinite(self.ub[j]) else None
            if lo_j is not None and xs < lo_j:
                xs = lo_j
            if hi_j is not None and xs > hi_j:
                xs = hi_j
            total += a2 * xs * xs + rj * xs
        return _floor_float(total)


def _into_soc(z: np.ndarray) -> np.ndarray:
    """``z`` with its first entry raised until ``z_0 >= ||z_1:||`` holds exactly."""
    z = z.copy()
    tail = Fraction(0)
    for v in z[1:].tolist():
        tail += Fraction(v) ** 2
    t = max(float(z[0]), 0.0)
    if t < 0 or Fraction(t) ** 2 < tail:
        t = _ceil_float(Fraction(math.sqrt(float(tail))))
        while Fraction(t) ** 2 < tail:
            t = math.nextafter(t, math.inf)
    z[0] = t
    return z


def _psd_factor(zsvec: np.ndarray, n: int) -> np.ndarray:
    """A lower-triangular ``L`` (n x n) with ``L L'`` close to the matrix ``Z`` whose scaled upper
    triangle (Clarabel's PSDTriangleCone order: column-major, off-diagonals times sqrt 2) is
    ``zsvec``: the Cholesky factor of ``Z + delta I``, ``delta`` the least of 0, 1e-14 ||Z||, ...
    (doubling) for which the floating-point factorisation succeeds."""
    zm = np.zeros((n, n))
    k = 0
    for c in range(n):
        for r in range(c + 1):
            v = zsvec[k] if r == c else zsvec[k] / np.sqrt(2.0)
            zm[r, c] = zm[c, r] = v
            k += 1
    lam_min = float(np.linalg.eigvalsh(zm)[0])
    norm = float(np.max(np.abs(zm))) or 1.0
    delta = max(0.0, -lam_min) + 1e-14 * norm
    for _ in range(60):
        try:
            return np.linalg.cholesky(zm + delta * np.eye(n))
        except np.linalg.LinAlgError:
            delta *= 2.0
    raise np.linalg.LinAlgError("PSD block dual could not be factorised")
