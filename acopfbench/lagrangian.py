"""The partial Lagrangian of the ACOPF, the paper's eq. (2).

For multipliers ``mu = (mu_p, mu_q)`` ($/h per p.u., the sign convention of :mod:`acopfbench.acopf`,
so that the ACOPF's own ``lam_p, lam_q`` can be passed in unchanged)::

    L_mu(x) = sum_g c_g(pg_g) + mu_p' (P(V) + pd - Cg pg) + mu_q' (Q(V) + qd - Cg qg)

minimised over ``x = (va, vm, pg, qg)`` subject to the bounds on vm, pg, qg, the line limits
``|S_f|^2, |S_t|^2 <= rate_a^2`` and (where the network has them) the angle-difference limits; only
power balance is dualised.  The reference angles stay fixed.

The minimiser is found by IPOPT from one fixed, documented start, so that (load, mu) -> minimiser
is a deterministic map (the target of the paper's second network): by default the flat start of
:func:`acopfbench.start.flat_start`.  Nothing but the line limits and the periodicity of the
angles bounds the angles, so the faithful problem can have minimisers whose angles wind; the
*repairs* below are named options, off by default:

``va_bounds``         box on every non-reference angle, e.g. ``(-pi, pi)`` (the paper's section IV
                      restricts theta to [-pi, pi]);
``angle_diff_bound``  ``|va_f - va_t| <= bound`` (rad) on every branch;
``start``             ``"flat"`` (default) or ``"case"`` (the case file's own voltages).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .acopf import ACOPF_IPOPT_OPTIONS
from .formulation import (angle_difference_limits, angle_difference_rows, bound_free_angles, take, thermal_bounds,
                          thermal_rows)
from .network import Network
from .nlp import PolarNLP
from .start import Start, flat_start, make_start

#: IPOPT options of the Lagrangian solves (a bound on iterations: a minimiser that is not found
#: in 500 iterations is reported with IPOPT's status, never passed on as converged).
LAGRANGIAN_IPOPT_OPTIONS: dict = dict(ACOPF_IPOPT_OPTIONS, max_iter=500)

#: Named variants of the Lagrangian solve.  ``faithful`` is eq. (2) as written, from the flat
#: start, with IPOPT's defaults; the others are repairs measured beside it.
VARIANTS: dict[str, dict] = {
    "faithful": {},
    "box": {"va_bounds": (-np.pi, np.pi)},  # the paper's section IV restriction to [-pi, pi]
    "diffbound": {"angle_diff_bound": np.pi / 2},  # |va_f - va_t| <= pi/2 on every branch
    "adaptive": {"options": {"mu_strategy": "adaptive"}},  # same problem, IPOPT's adaptive barrier
}


def make_lagrangian(net: Network, variant: str = "faithful") -> "PartialLagrangian":
    """The :class:`PartialLagrangian` of a named variant (:data:`VARIANTS`)."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown Lagrangian variant {variant!r}; valid: {', '.join(VARIANTS)}")
    kw = dict(VARIANTS[variant])
    options = kw.pop("options", None)
    lag = PartialLagrangian(net, **kw, options=options)
    lag.variant = variant
    return lag


@dataclass
class LagrangianResult:
    """Minimiser of L_mu for one (load, mu)."""

    status: str
    success: bool
    value: float  # L_mu at the minimiser, $/h
    cost: float  # generation cost at the minimiser, $/h
    vm: np.ndarray
    va: np.ndarray
    pg: np.ndarray
    qg: np.ndarray
    iterations: int
    solve_time_s: float
    start: str
    options: dict = field(default_factory=dict)


class PartialLagrangian(PolarNLP):
    """L_mu of one network, built once with (pd, qd, mu_p, mu_q) as parameters."""

    kind = "lagrangian"
    default_options = LAGRANGIAN_IPOPT_OPTIONS

    def __init__(self, net: Network, va_bounds: tuple[float, float] | None = None,
                 angle_diff_bound: float | None = None, start: str = "flat", options: dict | None = None):
        t0 = time.perf_counter()
        super().__init__(net, options)
        self.variant = "custom"
        nb = self.nb
        self.va_bounds = va_bounds
        self.angle_diff_bound = angle_diff_bound
        self.start_kind = start
        self.pd_sym, self.qd_sym = ca.SX.sym("pd", nb), ca.SX.sym("qd", nb)
        self.mup_sym, self.muq_sym = ca.SX.sym("mu_p", nb), ca.SX.sym("mu_q", nb)
        m = self.model
        flows = m.branch_flows(self.vm, self.va)
        gp, gq = m.balance(self.vm, self.va, self.pg, self.qg, self.pd_sym, self.qd_sym, flows)
        self.cost_expr = m.cost(self.pg)
        self.f = self.cost_expr + ca.dot(self.mup_sym, gp) + ca.dot(self.muq_sym, gq)
        lim = self.lim
        sf, st = thermal_rows(*(take(v, lim) for v in flows))
        angl, ang_lo, ang_hi = angle_difference_limits(net, angle_diff_bound)
        th_lo, th_hi = thermal_bounds(net, lim)
        self.n_lim, self.ang_rows = len(lim), angl
        self.g = ca.vertcat(sf, st, angle_difference_rows(self.va, net, angl))
        self.lbg, self.ubg = np.r_[th_lo, ang_lo], np.r_[th_hi, ang_hi]
        bound_free_angles(net, self.lbx, self.ubx, self.i_va, va_bounds)
        self.p = ca.vertcat(self.pd_sym, self.qd_sym, self.mup_sym, self.muq_sym)
        self.nlp = {"x": self.x, "p": self.p, "f": self.f, "g": self.g}
        self._cost_fn = ca.Function("cost", [self.x], [self.cost_expr])
        self._value_fn = ca.Function("lagrangian_value", [self.x, self.p], [self.f])
        lam_h = ca.SX.sym("lam_h", self.g.numel())
        lam_x = ca.SX.sym("lam_x", self.nx)
        stat = ca.gradient(self.f, self.x) + ca.mtimes(ca.jacobian(self.g, self.x).T, lam_h) + lam_x
        self._stationarity = ca.Function("stationarity", [self.x, self.p, lam_h, lam_x], [stat])
        self.build_time_s = time.perf_counter() - t0
        self.solver()

    def fixed_start(self) -> Start:
        """The one start every solve uses (``start`` option), clipped into the angle box if any."""
        st = flat_start(self) if self.start_kind == "flat" else make_start(self, self.start_kind)
        x0 = np.clip(st.x0, self.lbx, self.ubx)
        return Start(st.kind, x0)

    def params(self, pd, qd, mu_p, mu_q) -> np.ndarray:
        arrs = []
        for name, v in (("pd", pd), ("qd", qd), ("mu_p", mu_p), ("mu_q", mu_q)):
            v = np.asarray(v, float).ravel()
            if v.shape != (self.nb,) or not np.all(np.isfinite(v)):
                raise ValueError(f"{self.net.name}: {name} must be {self.nb} finite numbers, got shape {v.shape}")
            arrs.append(v)
        return np.concatenate(arrs)

    def solve(self, mu_p, mu_q, pd=None, qd=None, options: dict | None = None) -> LagrangianResult:
        """Minimise L_mu from the fixed start; returns the minimiser and IPOPT's status."""
        pd = self.net.pd if pd is None else pd
        qd = self.net.qd if qd is None else qd
        p = self.params(pd, qd, mu_p, mu_q)
        st = self.fixed_start()
        out = self.run(self.solver(options), x0=st.x0, p=p, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        va, vm, pg, qg = self.unpack(out.x)
        # evaluated at the returned point (IPOPT's f is 0.0 when it stops before evaluating); NaN
        # at a NaN/inf point
        value = float(self._value_fn(out.x, p)) if out.finite else float("nan")
        cost = float(self._cost_fn(out.x)) if out.finite else float("nan")
        return LagrangianResult(
            status=out.status, success=out.converged and out.finite and np.isfinite(value),
            value=value, cost=cost, vm=vm, va=va, pg=pg, qg=qg, iterations=out.iterations,
            solve_time_s=out.solve_time_s, start=st.kind, options=self.merged_options(options),
        )

    def stationarity(self, x, pd, qd, mu_p, mu_q, lam_h, lam_x) -> np.ndarray:
        """grad_x L_mu(x) + J_h(x)' lam_h + lam_x: the KKT stationarity residual of eq. (2) with
        multipliers ``lam_h`` of its kept constraints (line, then angle rows) and ``lam_x`` of the bounds."""
        return np.asarray(self._stationarity(x, self.params(pd, qd, mu_p, mu_q), lam_h, lam_x)).ravel()
