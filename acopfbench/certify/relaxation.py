"""The second-order-cone (SOC) relaxation of the ACOPF: a convex lower bound that certifies optima.

Jabr's relaxation (R. A. Jabr, "Radial distribution load flow using conic programming", IEEE Trans.
Power Systems 21(3), 2006) in the W-space form of PowerModels' ``SOCWRPowerModel`` (Coffrin,
Hijazi, Van Hentenryck, "The QC relaxation", IEEE Trans. Power Systems 31(4), 2016; PowerModels
``src/form/wr.jl``).  The products of the complex voltages are replaced by lifted variables

    w_i  = vm_i^2                                  (n_bus),   vmin_i^2 <= w_i <= vmax_i^2
    wr_k + j wi_k = V_i conj(V_j)                  (one per bus pair k = (i, j))

where a bus pair is the ordered (from, to) pair of a branch; parallel branches share one pair, and a
branch that runs the other way along a pair uses ``V_t conj(V_f) = wr - j wi`` (PowerModels flips
such branches, ``correct_branch_directions!``, to the same effect).  In these variables the AC
equations of :mod:`acopfbench.opf.formulation` become linear: with ``S_f = V_f conj(yff V_f + yft V_t)``
and the two-port admittances of :meth:`Network.branch_admittances` (taps and phase shifts included),

    pf =  g_ff w_f + g_ft wr + b_ft wi        qf = -b_ff w_f - b_ft wr + g_ft wi
    pt =  g_tt w_t + g_tf wr - b_tf wi        qt = -b_tt w_t - b_tf wr - g_tf wi

(p.u.), and power balance is ``P_i(W) + pd_i - sum_{g at i} pg_g = 0`` with
``P_i(W) = sum pf + sum pt + gs_i w_i`` and ``Q_i(W) = sum qf + sum qt - bs_i w_i``, the sign
convention of the ACOPF (:mod:`acopfbench.opf.acopf`).  What is non-convex in these variables, the
condition ``wr^2 + wi^2 = w_i w_j`` on each pair and the consistency of the angles round every
cycle, is relaxed: the cycle condition is dropped and the pair condition becomes the rotated
second-order cone

    wr_k^2 + wi_k^2 <= w_i w_j                                              (Jabr 2006)

The remaining constraints are those of PowerModels' ``build_opf`` for ``SOCWRPowerModel``:

* thermal limits ``pf^2 + qf^2 <= rate_a^2`` and ``pt^2 + qt^2 <= rate_a^2`` where rate_a is finite;
* angle-difference limits of a pair, ``angmin <= angle(wr + j wi) <= angmax``, written as the two
  half-planes ``sin(angmax) wr - cos(angmax) wi >= 0`` and ``cos(angmin) wi - sin(angmin) wr >= 0``
  (for ``|ang| < pi/2`` these are PowerModels' ``tan(angmin) wr <= wi <= tan(angmax) wr``);
  they are imposed where both limits are finite and ``angmax - angmin <= pi``: a wider sector, or
  a one-sided limit on the ACOPF's unbounded angles, allows directions whose convex hull is the
  whole plane, so nothing valid is lost;
* PowerModels' bounds on wr, wi (``ref_calc_voltage_product_bounds``) where both pair limits lie in
  [-pi/2, pi/2], e.g. ``wr >= vmin_i vmin_j min(cos angmin, cos angmax) > 0``; otherwise the
  bounds ``|wr|, |wi| <= vmax_i vmax_j`` that the cone already implies;
* the lifted nonlinear cuts (LNC) of Coffrin, Hijazi, Van Hentenryck (arXiv:1512.04644) that
  PowerModels' ``constraint_voltage_angle_difference`` for W-space models adds
  (``cut_complex_product_and_angle_difference``), where both pair limits lie in [-pi/2, pi/2].

PowerModels imposes the angle limits and LNCs per branch; here they are imposed once per pair
with the intersection of its branches' limits (the same set for the half-planes, and the same LNCs
where parallel branches have equal limits, as in every case tested).  PowerModels' data correction also
invents limits the network does not have (+-60 degrees where a case has none, thermal limits where
rate_a = 0): this module does not, so its bound is a bound on :class:`acopfbench.opf.acopf.ACOPF` as
built from the same :class:`Network`.

The objective is the generation cost ``sum_g c0 + c1 pg + c2 pg^2`` ($/h, pg in p.u.), which must
be convex (degree <= 2, ``c2 >= 0``).  The problem is convex, so IPOPT's optimum is global and its
objective is a lower bound on every ACOPF solution of the same loads (up to IPOPT's tolerances,
``tol`` 1e-8: it is the cost of a primal point, not a rigorous floating-point dual bound); the gap
``(f_AC - f_SOC) / f_AC`` (:func:`optimality_gap`) bounds how far an ACOPF solution can be from the
global optimum.

The NLP is built once per network in CasADi SX with the loads (pd, qd) as parameters, with one IPOPT
solver object (:class:`SOCRelaxation`, on :class:`acopfbench.opf.nlp.NLPBase`); :meth:`SOCRelaxation.solve`
solves it for given loads.  The W-space data (bus pairs, limits, bounds) are in :mod:`acopfbench.certify.wspace`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.sparse as sp

from acopfbench.opf.formulation import cost_expression, largest_violation, take, thermal_bounds, thermal_rows, to_dm
from acopfbench.grid.network import Network
from acopfbench.opf.nlp import NLPBase
from acopfbench.opf.start import mid_range
from acopfbench.core.tolerances import FEASIBILITY_TOL
from acopfbench.certify.wspace import (bus_pairs, check_convex_cost, half_plane_pairs, lift, lnc_pairs,
                                       pair_angle_limits, voltage_product_bounds, w_slices)

#: IPOPT options for every relaxation solve unless overridden (logged with every result).  The
#: adaptive barrier update with the objective scaled down by 100 (costs are 1e3..1e5 $/h) takes the
#: median iteration count on loads x U(0.9, 1.1) from 84 to 21 on case39 and from 149 to 30 on
#: case118mod (monotone barrier: 29 and 48); the bound moves by less than 1e-7 relative.
SOC_IPOPT_OPTIONS: dict = {
    "tol": 1e-8,
    "constr_viol_tol": 1e-7,
    "mu_strategy": "adaptive",
    "obj_scaling_factor": 1e-2,
    "max_iter": 500,
    "linear_solver": "mumps",
    "print_level": 0,
    "sb": "yes",
}

#: Version of the SOC relaxation behind the certificates, part of the dataset key: raise it when
#: the formulation changes in a way its IPOPT options do not show (cached lower bounds are then stale).
RELAXATION_VERSION = 1


@dataclass
class RelaxationResult:
    """One solve of the SOC relaxation: the lower bound ($/h) and how it was obtained.

    ``lower_bound`` is NaN unless ``success`` (IPOPT converged and the point satisfies every
    constraint to :data:`acopfbench.core.tolerances.FEASIBILITY_TOL`); ``pg`` (p.u.) and ``w`` (p.u.^2)
    are the relaxed solution; ``max_cone_gap = max_k (w_i w_j - wr_k^2 - wi_k^2)`` (p.u.^2) is 0
    where the cone is tight on every pair (on a radial network the solution is then an AC
    solution; on a meshed one the angles must also close round each cycle)."""

    status: str
    success: bool
    lower_bound: float  # $/h, nan when not success
    iterations: int
    solve_time_s: float  # IPOPT's own wall time (solver.stats()["t_wall_total"])
    options: dict
    case: str = ""
    build_time_s: float = float("nan")
    max_violation: float = float("nan")  # largest constraint/bound violation, p.u.
    max_cone_gap: float = float("nan")
    pg: np.ndarray = field(repr=False, default=None)
    qg: np.ndarray = field(repr=False, default=None)
    w: np.ndarray = field(repr=False, default=None)

    def summary(self) -> dict:
        return {"case": self.case, "status": self.status, "success": self.success,
                "lower_bound": self.lower_bound, "iterations": self.iterations,
                "solve_time_s": self.solve_time_s, "build_time_s": self.build_time_s,
                "max_violation": self.max_violation, "max_cone_gap": self.max_cone_gap}


def optimality_gap(f_upper: float, f_lower: float) -> float:
    """Relative optimality gap ``(f_upper - f_lower) / f_upper`` (fraction, not percent): an
    ACOPF objective ``f_upper`` is at most this fraction above the global optimum when
    ``f_lower`` is a valid lower bound (NaN when either is NaN)."""
    return (float(f_upper) - float(f_lower)) / float(f_upper)


# ------------------------------------------------------------------------------------------------
# The relaxation
# ------------------------------------------------------------------------------------------------

class SOCRelaxation(NLPBase):
    """The SOC relaxation of one network, built once; :meth:`solve` solves it for given loads.

    Variables ``x = [w (n_bus), wr (n_pair), wi (n_pair), pg (n_gen), qg (n_gen)]`` (p.u.);
    parameters ``p = [pd (n_bus), qd (n_bus)]`` (p.u.); constraints ``g`` in this order:
    P balance (n_bus, = 0), Q balance (n_bus, = 0), thermal from and to (n_lim each,
    ``<= rate_a^2``), cone ``wr^2 + wi^2 - w_i w_j`` (n_pair, <= 0), angle half-planes
    (2 n_ang, >= 0), LNCs (2 n_lnc, >= their constants).  ``options`` are IPOPT options on top of
    :data:`SOC_IPOPT_OPTIONS`, fixed at construction (one solver object)."""

    kind = "soc"
    default_options = SOC_IPOPT_OPTIONS
    #: Only a full convergence certifies a bound: at IPOPT's "acceptable" level the dual infeasibility
    #: may be large, so the objective of the returned point can lie well above the relaxation's optimum.
    success_statuses = ("Solve_Succeeded",)

    def __init__(self, net: Network, options: dict | None = None):
        t0 = time.perf_counter()
        super().__init__(net, options)
        check_convex_cost(net)
        nb, ng = net.n_bus, net.n_gen
        pf_, pt_, bpair, bsign = bus_pairs(net)
        npair = len(pf_)
        self.nb, self.ng, self.n_pair = nb, ng, npair
        self.pair_f, self.pair_t, self.branch_pair, self.branch_sign = pf_, pt_, bpair, bsign
        self.i_w, self.i_wr, self.i_wi, self.i_pg, self.i_qg, self.nx = w_slices(nb, npair, ng)
        x = ca.SX.sym("x", self.nx)
        w, wr, wi, pg, qg = (x[s] for s in (self.i_w, self.i_wr, self.i_wi, self.i_pg, self.i_qg))
        pd = ca.SX.sym("pd", nb)
        qd = ca.SX.sym("qd", nb)
        #: (A_pf, A_qf, A_pt, A_qt), sparse (n_branch x nx): the branch flows are ``A @ x`` (p.u.)
        self.flow_matrices = self._flow_matrices()
        gp, gq = self._balance_rows(x, pd, qd)
        self.lim = np.flatnonzero(net.has_flow_limits)
        sf, st = self._thermal_rows(x)
        cone = wr ** 2 + wi ** 2 - take(w, pf_) * take(w, pt_)
        lo, hi = pair_angle_limits(net, bpair, bsign, npair)
        self.pair_angmin, self.pair_angmax = lo, hi
        g_ang = self._half_planes(wr, wi, lo, hi)
        c1, c2, b1, b2 = self._lifted_cuts(w, wr, wi, lo, hi)
        self.g = ca.vertcat(gp, gq, sf, st, cone, g_ang, c1, c2)
        na, nc = len(self.ang), len(self.lnc)
        th_lo, th_hi = thermal_bounds(net, self.lim)
        self.lbg = np.r_[np.zeros(2 * nb), th_lo, np.full(npair, -np.inf), np.zeros(2 * na), b1, b2]
        self.ubg = np.r_[np.zeros(2 * nb), th_hi, np.zeros(npair), np.full(2 * na + 2 * nc, np.inf)]
        vmin, vmax = net.vmin, net.vmax
        wr_min, wr_max, wi_min, wi_max = voltage_product_bounds(vmin[pf_], vmax[pf_], vmin[pt_], vmax[pt_], lo, hi)
        self.lbx = np.r_[vmin ** 2, wr_min, wi_min, net.pmin, net.qmin]
        self.ubx = np.r_[vmax ** 2, wr_max, wi_max, net.pmax, net.qmax]
        f = cost_expression(net.cost, pg, constant=float(np.sum(net.cost[:, 0])))
        self.f = f if isinstance(f, ca.SX) else ca.SX(f)
        self.x = x
        p = ca.vertcat(pd, qd)
        self.nlp = {"x": x, "p": p, "f": self.f, "g": self.g}
        self._eval = ca.Function("soc_eval", [x, p], [self.f, self.g])
        NLPBase.solver(self)  # the one solver, built now so that build and solve times stay apart
        self.build_time_s = time.perf_counter() - t0

    # --- construction steps ----------------------------------------------------------------------
    def _flow_matrices(self):
        """The W-space branch flows as sparse (n_branch x nx) matrices (module docstring)."""
        net, nb, npair = self.net, self.nb, self.n_pair
        nl = net.n_branch
        yff, yft, ytf, ytt = net.branch_admittances()
        l = np.arange(nl)
        col_f, col_t = net.f_bus, net.t_bus
        col_wr, col_wi = nb + self.branch_pair, nb + npair + self.branch_pair
        s = self.branch_sign.astype(float)

        def lin(c_own, own_col, c_wr, c_wi):
            return sp.csr_matrix((np.r_[c_own, c_wr, c_wi], (np.r_[l, l, l], np.r_[own_col, col_wr, col_wi])),
                                 shape=(nl, self.nx))

        return (lin(yff.real, col_f, yft.real, s * yft.imag), lin(-yff.imag, col_f, -yft.imag, s * yft.real),
                lin(ytt.real, col_t, ytf.real, -s * ytf.imag), lin(-ytt.imag, col_t, -ytf.imag, -s * ytf.real))

    def _balance_rows(self, x, pd, qd):
        """Power balance ``P(W) + pd - Cg pg`` and ``Q(W) + qd - Cg qg``, linear in ``x``."""
        net, nb, ng = self.net, self.nb, self.ng
        a_pf, a_qf, a_pt, a_qt = self.flow_matrices
        cf, ct, _ = net.incidence()
        ib = np.arange(nb)
        shunt_p = sp.csr_matrix((net.gs, (ib, ib)), shape=(nb, self.nx))
        shunt_q = sp.csr_matrix((-net.bs, (ib, ib)), shape=(nb, self.nx))
        gen_p = sp.csr_matrix((np.ones(ng), (net.gen_bus, self.i_pg.start + np.arange(ng))),
                              shape=(nb, self.nx))
        gen_q = sp.csr_matrix((np.ones(ng), (net.gen_bus, self.i_qg.start + np.arange(ng))),
                              shape=(nb, self.nx))
        a_p = cf.T @ a_pf + ct.T @ a_pt + shunt_p - gen_p
        a_q = cf.T @ a_qf + ct.T @ a_qt + shunt_q - gen_q
        return ca.mtimes(to_dm(a_p), x) + pd, ca.mtimes(to_dm(a_q), x) + qd

    def _thermal_rows(self, x):
        """``pf^2 + qf^2`` and ``pt^2 + qt^2`` on the branches with a finite rate_a."""
        lim = self.lim
        flows = [ca.mtimes(to_dm(a[lim]), x) for a in self.flow_matrices] if len(lim) else [ca.SX(0, 1)] * 4
        return thermal_rows(*flows)

    def _half_planes(self, wr, wi, lo, hi):
        """``sin(hi) wr - cos(hi) wi >= 0`` and ``cos(lo) wi - sin(lo) wr >= 0`` on the pairs
        :func:`acopfbench.certify.wspace.half_plane_pairs` selects."""
        ang = half_plane_pairs(lo, hi)
        self.ang = ang
        wr_a, wi_a = take(wr, ang), take(wi, ang)
        return ca.vertcat(np.sin(hi[ang]) * wr_a - np.cos(hi[ang]) * wi_a,
                          np.cos(lo[ang]) * wi_a - np.sin(lo[ang]) * wr_a)

    def _lifted_cuts(self, w, wr, wi, lo, hi):
        """The two LNCs ``c1 >= b1``, ``c2 >= b2`` of every pair :func:`acopfbench.certify.wspace.lnc_pairs`
        selects (PowerModels' ``cut_complex_product_and_angle_difference``)."""
        vmin, vmax = self.net.vmin, self.net.vmax
        lnc = lnc_pairs(lo, hi)
        self.lnc = lnc
        i_, j_ = self.pair_f[lnc], self.pair_t[lnc]
        vf_lb, vf_ub, vt_lb, vt_ub = vmin[i_], vmax[i_], vmin[j_], vmax[j_]
        phi, d = 0.5 * (hi[lnc] + lo[lnc]), 0.5 * (hi[lnc] - lo[lnc])
        sfv, stv = vf_lb + vf_ub, vt_lb + vt_ub
        proj = sfv * stv * (np.cos(phi) * take(wr, lnc) + np.sin(phi) * take(wi, lnc))
        wfl, wtl = take(w, i_), take(w, j_)
        c1 = proj - vt_ub * np.cos(d) * stv * wfl - vf_ub * np.cos(d) * sfv * wtl
        c2 = proj - vt_lb * np.cos(d) * stv * wfl - vf_lb * np.cos(d) * sfv * wtl
        b1 = vf_ub * vt_ub * np.cos(d) * (vf_lb * vt_lb - vf_ub * vt_ub)
        b2 = -vf_lb * vt_lb * np.cos(d) * (vf_lb * vt_lb - vf_ub * vt_ub)
        return c1, c2, b1, b2

    @property
    def solver(self) -> ca.Function:
        """The one IPOPT solver of this relaxation (its options are fixed at construction)."""
        return NLPBase.solver(self)

    @property
    def options(self) -> dict:
        """The IPOPT options of that solver: :data:`SOC_IPOPT_OPTIONS` updated with the constructor's."""
        return self.default_options

    # --- evaluation --------------------------------------------------------------------------
    def lift(self, vm, va, pg, qg) -> np.ndarray:
        """The point ``x`` of the relaxation that an AC point (vm p.u., va rad, pg, qg p.u.)
        maps to: ``w = vm^2``, ``wr + j wi = V_i conj(V_j)`` for each pair (i, j)."""
        return lift(vm, va, pg, qg, self.pair_f, self.pair_t)

    def branch_flows(self, x):
        """(pf, qf, pt, qt) (p.u., (n_branch,) each) at the relaxation's point ``x``."""
        x = np.asarray(x, float).ravel()
        return tuple(a @ x for a in self.flow_matrices)

    def violation(self, x, pd, qd) -> float:
        """Largest violation (p.u., or p.u.^2 for the quadratic rows) of the constraints and
        bounds at ``x``; NaN where ``x`` holds NaN or inf (:func:`formulation.largest_violation`)."""
        _, g = self._eval(x, np.r_[pd, qd])
        g = np.asarray(g).ravel()
        x = np.asarray(x).ravel()
        with np.errstate(invalid="ignore"):  # inf - inf only at an infinite point: NaN
            v = np.r_[self.lbg - g, g - self.ubg, self.lbx - x, x - self.ubx]
        return largest_violation(v)

    def start(self, pd) -> np.ndarray:
        """IPOPT's initial point for loads ``pd``: ``w = 1``, ``wr = 1``, ``wi = 0`` (flat
        voltages, on the cone's boundary), every pg at the same fraction of its range such that
        total generation equals total load, qg at the middle of its bounds; clipped to the bounds.

        On 5- to 118-bus networks this start needs fewer and far more uniform iteration counts than
        pg at mid-range (case118mod, whose Pmax are x7: median 30 against 41, at most 31 against
        238 on loads x U(0.9, 1.1)); starting strictly inside the cone (wr = 0.95) made IPOPT stall
        on pglib_opf_case118_ieee."""
        net = self.net
        lo = np.where(np.isfinite(net.pmin), net.pmin, 0.0)
        hi = np.where(np.isfinite(net.pmax), net.pmax, lo + 1.0)
        frac = np.clip((np.sum(pd) - lo.sum()) / max(float(np.sum(hi - lo)), 1e-12), 0.0, 1.0)
        x0 = np.r_[np.ones(self.nb), np.ones(self.n_pair), np.zeros(self.n_pair), lo + frac * (hi - lo),
                   mid_range(net.qmin, net.qmax)]
        return np.clip(x0, self.lbx, self.ubx)

    def loads(self, pd=None, qd=None):
        return self.net.check_loads(pd, qd)

    # --- solve ---------------------------------------------------------------------------------
    def solve(self, pd=None, qd=None) -> RelaxationResult:
        """Solve the relaxation for loads (pd, qd) (p.u., (n_bus,) each; the network's when None).

        ``lower_bound`` ($/h) is the relaxation's optimal cost, a lower bound on the cost of every
        ACOPF solution at these loads; NaN when IPOPT did not converge ("Solve_Succeeded") or the
        point it returned violates a constraint by more than FEASIBILITY_TOL."""
        pd, qd = self.loads(pd, qd)
        out = self.run(self.solver, x0=self.start(pd), p=np.r_[pd, qd], lbx=self.lbx, ubx=self.ubx,
                       lbg=self.lbg, ubg=self.ubg)
        x = out.x
        finite = out.finite and np.isfinite(out.f)
        viol = self.violation(x, pd, qd) if finite else float("nan")
        success = out.converged and finite and viol <= FEASIBILITY_TOL
        w, wr, wi = x[self.i_w], x[self.i_wr], x[self.i_wi]
        cone_gap = float(np.max(w[self.pair_f] * w[self.pair_t] - wr ** 2 - wi ** 2)) if self.n_pair else 0.0
        return RelaxationResult(
            status=out.status, success=success,
            lower_bound=out.f if success else float("nan"),
            iterations=out.iterations, solve_time_s=out.solve_time_s,
            options=dict(self.options), case=self.net.name, build_time_s=self.build_time_s,
            max_violation=viol, max_cone_gap=cone_gap if finite else float("nan"),
            pg=x[self.i_pg], qg=x[self.i_qg], w=w,
        )

