"""The ACOPF of the paper's eq. (1) in polar form, as MATPOWER models it, in CasADi SX + IPOPT.

Variables ``x = [va (n_bus), vm (n_bus), pg (n_gen), qg (n_gen)]`` in p.u. and rad; parameters
``p = [pd (n_bus), qd (n_bus)]`` (the loads, p.u.); constraints ``g`` in this order:

====================  =======================================  ===========================
block                 expression                               bounds
====================  =======================================  ===========================
``gp`` (n_bus)        P(V) + pd - Cg pg                        = 0   (eq. 1b)
``gq`` (n_bus)        Q(V) + qd - Cg qg                        = 0   (eq. 1c)
``sf`` (n_lim)        pf^2 + qf^2                              <= rate_a^2 (eq. 1i, from end)
``st`` (n_lim)        pt^2 + qt^2                              <= rate_a^2 (to end)
``ang`` (n_ang)       va_f - va_t                              in [angmin, angmax]
====================  =======================================  ===========================

with bounds ``vmin <= vm <= vmax``, ``pmin <= pg <= pmax``, ``qmin <= qg <= qmax`` and the
reference angles fixed at their case values (MATPOWER's convention).  Only branches with a finite
``rate_a`` get flow constraints and only angle-limited branches (MATPOWER's rule) get ``ang`` rows.

Multipliers follow CasADi/IPOPT's Lagrangian ``f + lam_g' g + lam_x' x``: ``lam_p`` is the
multiplier of ``gp`` in $/h per p.u. of load, positive when more load costs more; MATPOWER's
``LAM_P`` ($/MWh) is ``lam_p / base_mva`` (:func:`lmp_mwh`).  Bound multipliers ``mu_*`` are
``lam_x`` (negative at an active lower bound, positive at an active upper bound), $/h per p.u.

The NLP is built once per network (:class:`ACOPF`) and solved per load; one IPOPT solver object
is created per distinct option set and cached, because CasADi fixes IPOPT's options at creation
(:class:`acopfbench.opf.nlp.NLPBase`).  The rows are the templates of :mod:`acopfbench.opf.formulation`;
the starts are built by :mod:`acopfbench.opf.start` (import them from there).

**Outages as parameters** (``ACOPF(net, outages=True)``, the N-1 datasets): the parameters are
``p = [pd, qd, br_on (n_branch), gen_on (n_gen)]``, the statuses 1.0 (in service) or 0.0 (out), so
that one NLP serves every outage and nothing is rebuilt per sample.  A branch's four flows are
multiplied by its status (an out branch carries nothing, its line charging included, and its
thermal rows read ``0 <= rate_a^2``); its angle-difference row is freed per solve (bounds
``[-inf, inf]``); an out generator's ``pg``, ``qg`` bounds are ``[0, 0]`` per solve and its cost,
constant included, is weighted by its status (:func:`~acopfbench.opf.formulation.weighted_cost_expression`).
The rows and variables keep their positions, so a start or a multiplier vector of the intact
network fits every outage.  Solved with :class:`~acopfbench.grid.outage.Outage` ``outage=``, this is
the ACOPF of :func:`acopfbench.grid.outage.without` (the element taken out of the case; pinned by
``tests/test_outage.py``).  Discovery's derived problems extend the plain NLP's parameters, so
discovery runs on an ACOPF built without ``outages``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from acopfbench.opf.formulation import (angle_difference_limits, angle_difference_rows, bound_free_angles,
                                        largest_violation, take, thermal_bounds, thermal_rows,
                                        weighted_cost_expression)
from acopfbench.grid.network import Network
from acopfbench.grid.outage import Outage
from acopfbench.opf.nlp import IpoptOutcome, PolarNLP
from acopfbench.opf.start import Start, make_start
from acopfbench.core.tolerances import FEASIBILITY_TOL

#: IPOPT options used for every ACOPF solve unless overridden (logged with every result).
ACOPF_IPOPT_OPTIONS: dict = {
    "tol": 1e-8,
    "constr_viol_tol": 1e-6,
    "max_iter": 1000,
    "bound_relax_factor": 0.0,  # no relaxation of the bounds: the default 1e-8 shifts case197's optimum by 3e-5
    "linear_solver": "mumps",
    "print_level": 0,
    "sb": "yes",
}



def lmp_mwh(lam_p: np.ndarray, base_mva: float) -> np.ndarray:
    """Convert ``lam_p`` ($/h per p.u.) to MATPOWER's ``LAM_P`` ($/MWh)."""
    return np.asarray(lam_p) / base_mva


@dataclass
class SolveResult:
    """One IPOPT solve of an ACOPF-type problem: status, solution, multipliers, timings, setup."""

    case: str
    status: str
    success: bool
    objective: float  # $/h
    vm: np.ndarray
    va: np.ndarray
    pg: np.ndarray
    qg: np.ndarray
    lam_p: np.ndarray  # $/h per p.u., multiplier of the P balance
    lam_q: np.ndarray
    mu_sf: np.ndarray  # multipliers of |S_f|^2 <= rate^2 (branches with limits)
    mu_st: np.ndarray
    mu_ang: np.ndarray
    mu_vm: np.ndarray  # bound multipliers (lam_x): <0 lower bound active, >0 upper bound active
    mu_pg: np.ndarray
    mu_qg: np.ndarray
    iterations: int
    solve_time_s: float  # IPOPT's own wall time (solver.stats()["t_wall_total"])
    build_time_s: float
    start: str
    options: dict
    max_violation: float  # largest constraint/bound violation at the returned point, p.u.
    pd: np.ndarray
    qd: np.ndarray
    x: np.ndarray = field(repr=False, default=None)
    lam_x: np.ndarray = field(repr=False, default=None)
    lam_g: np.ndarray = field(repr=False, default=None)

    def summary(self) -> dict:
        return {
            "case": self.case, "status": self.status, "success": self.success,
            "objective": self.objective, "iterations": self.iterations,
            "solve_time_s": self.solve_time_s, "build_time_s": self.build_time_s,
            "start": self.start, "max_violation": self.max_violation,
        }



class ACOPF(PolarNLP):
    """The ACOPF of one network, built once; :meth:`solve` solves it for given loads and start
    (and, built with ``outages=True``, a given :class:`Outage`: module docstring)."""

    kind = "acopf"
    default_options = ACOPF_IPOPT_OPTIONS

    def __init__(self, net: Network, va_bounds: tuple[float, float] | None = None, options: dict | None = None,
                 outages: bool = False):
        t0 = time.perf_counter()
        super().__init__(net, options)
        self.outages = bool(outages)
        self.pd_sym = ca.SX.sym("pd", net.n_bus)
        self.qd_sym = ca.SX.sym("qd", net.n_bus)
        m = self.model
        flows = m.branch_flows(self.vm, self.va)
        p = [self.pd_sym, self.qd_sym]
        if self.outages:
            self.br_on = ca.SX.sym("br_on", net.n_branch)
            self.gen_on = ca.SX.sym("gen_on", net.n_gen)
            flows = tuple(v * self.br_on for v in flows)
            p += [self.br_on, self.gen_on]
        gp, gq = m.balance(self.vm, self.va, self.pg, self.qg, self.pd_sym, self.qd_sym, flows)
        lim = self.lim
        sf, st = thermal_rows(*(take(v, lim) for v in flows))
        angl, ang_lo, ang_hi = angle_difference_limits(net)
        self.g = ca.vertcat(gp, gq, sf, st, angle_difference_rows(self.va, net, angl))
        th_lo, th_hi = thermal_bounds(net, lim)
        self.lbg = np.r_[np.zeros(2 * self.nb), th_lo, ang_lo]
        self.ubg = np.r_[np.zeros(2 * self.nb), th_hi, ang_hi]
        self.n_lim, self.n_ang = len(lim), len(angl)
        self.f = weighted_cost_expression(net.cost, self.pg, self.gen_on) if self.outages else m.cost(self.pg)
        bound_free_angles(net, self.lbx, self.ubx, self.i_va, va_bounds)
        self.nlp = {"x": self.x, "p": ca.vertcat(*p), "f": self.f, "g": self.g}
        self._eval = ca.Function("acopf_eval", [self.x, self.nlp["p"]], [self.f, self.g])
        self.build_time_s = time.perf_counter() - t0
        self.solver()  # build the default solver now so that build and solve times stay apart

    # --- loads and outages ---------------------------------------------------------------------
    def loads(self, pd=None, qd=None):
        return self.net.check_loads(pd, qd)

    def _outage(self, outage: Outage | None) -> Outage | None:
        """``outage`` checked against this NLP: None (or an empty one) on a plain ACOPF; an outage
        other than none needs one built with ``outages=True`` (:class:`ValueError` otherwise)."""
        if outage is None or (outage.none and not self.outages):
            return None
        if not self.outages:
            raise ValueError(f"{self.net.name}: outage {outage.label()} given to an ACOPF built without outage "
                             f"parameters (ACOPF(net, outages=True))")
        return outage.check(self.net)

    def params(self, pd, qd, outage: Outage | None = None) -> np.ndarray:
        """The parameter vector ``p`` of loads (pd, qd) and, with outage parameters, the statuses of
        ``outage`` (every element in service where None)."""
        if not self.outages:
            self._outage(outage)
            return np.r_[pd, qd]
        o = self._outage(outage) or Outage()
        return np.r_[pd, qd, o.branch_status(self.net.n_branch), o.gen_status(self.ng)]

    def bounds(self, outage: Outage | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(lbx, ubx, lbg, ubg)`` of a solve under ``outage``: the out generator's pg, qg fixed at 0,
        the out branch's angle-difference row freed (module docstring); this NLP's own without one."""
        o = self._outage(outage)
        if o is None or o.none:
            return self.lbx, self.ubx, self.lbg, self.ubg
        lbx, ubx, lbg, ubg = self.lbx.copy(), self.ubx.copy(), self.lbg.copy(), self.ubg.copy()
        if o.gen >= 0:
            for i in (self.i_pg.start + o.gen, self.i_qg.start + o.gen):
                lbx[i] = ubx[i] = 0.0
        if o.branch >= 0:
            rows = np.flatnonzero(self.angl == o.branch) + 2 * self.nb + 2 * self.n_lim
            lbg[rows], ubg[rows] = -np.inf, np.inf
        return lbx, ubx, lbg, ubg

    # --- evaluation --------------------------------------------------------------------------
    def violation(self, x, pd, qd, outage: Outage | None = None) -> float:
        """Largest violation (p.u.) of the constraints and bounds at ``x`` (under ``outage``): balance
        residuals, flow limits as |S| - rate, angle limits, variable bounds; NaN where ``x`` holds NaN
        or inf (:func:`largest_violation`)."""
        lbx, ubx, lbg, ubg = self.bounds(outage)
        f, g = self._eval(x, self.params(pd, qd, outage))
        g = np.asarray(g).ravel()
        x = np.asarray(x).ravel()
        nb2 = 2 * self.nb
        viol = [np.abs(g[:nb2])]
        if self.n_lim:
            s = np.sqrt(np.maximum(g[nb2:nb2 + 2 * self.n_lim], 0.0))
            viol.append(s - np.sqrt(ubg[nb2:nb2 + 2 * self.n_lim]))
        if self.n_ang:
            a = g[nb2 + 2 * self.n_lim:]
            with np.errstate(invalid="ignore"):  # a freed row: -inf - a, a - inf, never a violation
                viol += [lbg[nb2 + 2 * self.n_lim:] - a, a - ubg[nb2 + 2 * self.n_lim:]]
        with np.errstate(invalid="ignore"):  # inf - inf at an infinite point: NaN, reported as such
            viol += [lbx - x, x - ubx]
        return largest_violation(*viol)

    # --- solve ---------------------------------------------------------------------------------
    def solve(self, pd=None, qd=None, start: Start | str = "flat", options: dict | None = None,
              seed: int | None = None, outage: Outage | None = None) -> SolveResult:
        """Solve for loads (pd, qd) (p.u.; nominal when None) from ``start`` ('flat', 'default', 'random', 'case'
        or a :class:`Start`), with IPOPT ``options`` on top of :data:`ACOPF_IPOPT_OPTIONS` and
        of those the start asks for; ``outage``: the elements out of service (an ACOPF built with
        ``outages=True``; None: none)."""
        pd, qd = self.loads(pd, qd)
        if isinstance(start, str):
            start = make_start(self, start, seed=seed, pd=pd, qd=qd)
        self.check_start(start)
        opts = dict(start.options)
        opts.update(options or {})
        solver = self.solver(opts)
        lbx, ubx, lbg, ubg = self.bounds(outage)
        args = {"x0": start.x0, "p": self.params(pd, qd, outage), "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
        if start.lam_x0 is not None:
            args["lam_x0"] = start.lam_x0
        if start.lam_g0 is not None:
            args["lam_g0"] = start.lam_g0
        out = self.run(solver, **args)
        return self.result(out, pd, qd, start, self.merged_options(opts), outage)

    def not_solved(self, pd, qd, status: str, start: str, outage: Outage | None = None) -> SolveResult:
        """The record of a solve that was not run (``status`` says why): every array NaN, shaped
        as a solve's, no iterations."""
        pd, qd = self.loads(pd, qd)
        nan = np.full(self.nx, np.nan)
        out = IpoptOutcome(status=status, converged=False, x=nan, lam_x=nan.copy(),
                           lam_g=np.full(len(self.lbg), np.nan), f=float("nan"), finite=False,
                           iterations=0, solve_time_s=0.0)
        return self.result(out, pd, qd, Start(start, nan), {}, outage)

    def cached_solver(self, key, build):
        """A solver of a problem derived from this ACOPF (discovery's modified problems), built by
        ``build()`` once per ACOPF object and ``key``, then kept."""
        cache = self.__dict__.setdefault("_derived_solvers", {})
        if key not in cache:
            cache[key] = build()
        return cache[key]

    def result(self, out: IpoptOutcome, pd, qd, start, opts, outage: Outage | None = None) -> SolveResult:
        """An IPOPT outcome ``out`` at loads (pd, qd) (under ``outage``) from ``start`` judged as
        :meth:`solve` judges its own (success: converged, finite, the point feasible; objective and
        violation evaluated at the returned point): also for outcomes of derived problems and
        cached records."""
        x, lam_g, lam_x = out.x, out.lam_g, out.lam_x
        va, vm, pg, qg = self.unpack(x)
        nb, nl = self.nb, self.n_lim
        # objective and violation evaluated at the returned point (IPOPT's own f is 0.0 when it
        # stops before evaluating, Invalid_Number_Detected); where the point or its constraint
        # values hold NaN/inf, both are NaN
        viol = self.violation(x, pd, qd, outage) if out.finite else float("nan")
        objective = float(self._eval(x, self.params(pd, qd, outage))[0]) if np.isfinite(viol) else float("nan")
        success = out.converged and out.finite and np.isfinite(objective) and viol <= FEASIBILITY_TOL
        return SolveResult(
            case=self.net.name, status=out.status, success=success,
            objective=objective,
            vm=vm, va=va, pg=pg, qg=qg,
            lam_p=lam_g[:nb], lam_q=lam_g[nb:2 * nb],
            mu_sf=lam_g[2 * nb:2 * nb + nl], mu_st=lam_g[2 * nb + nl:2 * nb + 2 * nl],
            mu_ang=lam_g[2 * nb + 2 * nl:],
            mu_vm=lam_x[self.i_vm], mu_pg=lam_x[self.i_pg], mu_qg=lam_x[self.i_qg],
            iterations=out.iterations, solve_time_s=out.solve_time_s,
            build_time_s=self.build_time_s,
            start=start.kind, options=dict(opts), max_violation=viol, pd=pd, qd=qd,
            x=x, lam_x=lam_x, lam_g=lam_g,
        )
