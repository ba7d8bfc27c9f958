"""The partial Lagrangian of the ACOPF, the paper's eq. (2).

For multipliers ``mu = (mu_p, mu_q)`` ($/h per p.u., the sign convention of :mod:`acopfbench.opf.acopf`,
so that the ACOPF's own ``lam_p, lam_q`` can be passed in unchanged)::

    L_mu(x) = sum_g c_g(pg_g) + mu_p' (P(V) + pd - Cg pg) + mu_q' (Q(V) + qd - Cg qg)

minimised over ``x = (va, vm, pg, qg)`` subject to the bounds on vm, pg, qg, the line limits
``|S_f|^2, |S_t|^2 <= rate_a^2`` and (where the network has them) the angle-difference limits; only
power balance is dualised.  The reference angles stay fixed.

The minimiser is found by IPOPT from one fixed, documented start, so that (load, mu) -> minimiser
is a deterministic map (the target of the paper's second network): by default the flat start of
:func:`acopfbench.opf.start.flat_start`.  Nothing but the line limits and the periodicity of the
angles bounds the angles, so the faithful problem can have minimisers whose angles wind; the
*repairs* below are named options, off by default:

``va_bounds``         box on every non-reference angle, e.g. ``(-pi, pi)`` (the paper's section IV
                      restricts theta to [-pi, pi]);
``angle_diff_bound``  ``|va_f - va_t| <= bound`` (rad) on every branch;
``start``             ``"flat"`` (default) or ``"case"`` (the case file's own voltages).

**Continuation** (``solve(..., warm=earlier)``): IPOPT warm-started at an earlier successful
solve's primal-dual point (:data:`CONTINUATION_OPTIONS`); the datasets' continuation solve
(``data.lagrangian_solve=continuation``, :func:`acopfbench.data.targets.lagrangian_targets`) starts
every target from the flat-start minimisers of its branch ("anchors") and keeps the lowest L_mu.

**How it is minimised (``split``; default False: the joint solve, with which every committed
result was made, until the paper grid is regenerated with the split solve).**  Only power balance is dualised, and no kept
constraint couples the voltages with the generators, so L_mu separates exactly::

    L_mu(x) = [mu_p' P(V) + mu_q' Q(V)]                     over (va, vm), line and angle limits
            + [sum_g c_g(pg_g) - mu_p[bus_g] pg_g - mu_q[bus_g] qg_g]   over the pg, qg boxes
            + mu_p' pd + mu_q' qd

and its minimiser is the pair of the two parts' minimisers.  With ``split`` each part is its own
IPOPT problem from the same fixed start (the voltage part is the only non-convex one; the
generator part is convex and separable, solved by IPOPT so that its flat directions -- a
generator whose ``mu_q`` is ~0 leaves L_mu flat in its qg -- end at IPOPT's barrier centre, as in
the joint solve).  ``split=False`` solves the joint problem as before (measured beside it in
benchmarks/bench_lagrangian_scale.py).  Why: in the joint problem IPOPT's inertia correction and
step length are shared by both parts, so the voltage part's indefinite Hessian (regularisation
up to 1e10 on case118mod) also throttles the generators, and the joint solve needs 93-2700
iterations on case118mod's global multipliers where the voltage part alone needs 53-71; where
both reach the same minimiser, it is the same point to 2e-6 rad, and where they differ the split
solve's value of L_mu is lower (benchmarks/RESULTS_lagrangian_scale.md).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from acopfbench.opf.acopf import ACOPF_IPOPT_OPTIONS
from acopfbench.opf.formulation import (angle_difference_limits, angle_difference_rows, bound_free_angles, take, thermal_bounds,
                          thermal_rows)
from acopfbench.grid.network import Network
from acopfbench.opf.nlp import IpoptOutcome, NLPBase, PolarNLP
from acopfbench.opf.start import WARM_START_OPTIONS, Start, flat_start, make_start, warm_start

#: IPOPT options of the Lagrangian solves (a bound on iterations: a minimiser that is not found
#: in 500 iterations is reported with IPOPT's status, never passed on as converged).
LAGRANGIAN_IPOPT_OPTIONS: dict = dict(ACOPF_IPOPT_OPTIONS, max_iter=500)

#: Version of how the minimiser is computed: 2 = the split solve exists (opt-in, ``split=True``; to
#: join the targets' cache key when datasets can choose it); the default joint solve is version 1's.
LAGRANGIAN_VERSION = 2

#: IPOPT options of a continuation solve (``solve(..., warm=...)``): the ACOPF's warm-start
#: options (:data:`acopfbench.opf.start.WARM_START_OPTIONS`) with looser pushes (1e-6) and a larger
#: barrier parameter (1e-4), since the earlier point solved other multipliers.
CONTINUATION_OPTIONS: dict = {**WARM_START_OPTIONS,
                              **{k: 1e-6 for k in WARM_START_OPTIONS if k.endswith(("_push", "_frac"))},
                              "mu_init": 1e-4}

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
    #: the split solve's two parts: IPOPT status and iterations of the generator part (the
    #: voltage part's are ``status`` and ``iterations`` minus these); "" and 0 for a joint solve
    gen_status: str = ""
    gen_iterations: int = 0
    #: the primal-dual point IPOPT returned (x, bound and constraint multipliers), the start of a
    #: continuation solve (:meth:`PartialLagrangian.solve` with ``warm``)
    x: np.ndarray | None = field(default=None, repr=False)
    lam_x: np.ndarray | None = field(default=None, repr=False)
    lam_g: np.ndarray | None = field(default=None, repr=False)


class PartialLagrangian(PolarNLP):
    """L_mu of one network, built once with (pd, qd, mu_p, mu_q) as parameters."""

    kind = "lagrangian"
    default_options = LAGRANGIAN_IPOPT_OPTIONS

    def __init__(self, net: Network, va_bounds: tuple[float, float] | None = None,
                 angle_diff_bound: float | None = None, start: str = "flat", options: dict | None = None,
                 split: bool = False):
        t0 = time.perf_counter()
        super().__init__(net, options)
        self.variant = "custom"
        nb = self.nb
        self.va_bounds = va_bounds
        self.angle_diff_bound = angle_diff_bound
        self.start_kind = start
        self.split = bool(split)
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
        if self.split:
            self._build_parts(m, flows)
        self.build_time_s = time.perf_counter() - t0
        if not self.split:
            self.solver()

    def _build_parts(self, m, flows) -> None:
        """The two IPOPT problems of the split solve (module docstring): voltages and generators."""
        nb, net = self.nb, self.net
        xv = ca.vertcat(self.va, self.vm)
        p_inj, q_inj = m.bus_injections(self.vm, self.va, flows)
        mu = ca.vertcat(self.mup_sym, self.muq_sym)
        self.v_part = _Part(net, self.default_options, "lagrangian_v",
                            {"x": xv, "p": mu, "f": ca.dot(self.mup_sym, p_inj) + ca.dot(self.muq_sym, q_inj),
                             "g": self.g})
        xg = ca.vertcat(self.pg, self.qg)
        cg = m._mats(True)[2]
        f_g = (self.cost_expr - ca.dot(self.mup_sym, ca.mtimes(cg, self.pg))
               - ca.dot(self.muq_sym, ca.mtimes(cg, self.qg)))
        self.g_part = _Part(net, self.default_options, "lagrangian_gen",
                            {"x": xg, "p": mu, "f": f_g, "g": ca.SX(0, 1)})
        self.i_v = np.r_[np.arange(nb), nb + np.arange(nb)]
        self.i_g = np.r_[self.i_pg.start + np.arange(self.ng), self.i_qg.start + np.arange(self.ng)]
        self.v_part.solver(), self.g_part.solver()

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

    def solve(self, mu_p, mu_q, pd=None, qd=None, options: dict | None = None,
              warm: "LagrangianResult | None" = None) -> LagrangianResult:
        """Minimise L_mu from the fixed start; returns the minimiser and IPOPT's status.

        ``warm``: a continuation solve instead, started at the primal-dual point of an earlier
        successful solve (its ``x``, ``lam_x``, ``lam_g``; :data:`CONTINUATION_OPTIONS`), the
        start recorded as ``anchor``."""
        pd = self.net.pd if pd is None else pd
        qd = self.net.qd if qd is None else qd
        p = self.params(pd, qd, mu_p, mu_q)
        gen_status, gen_iterations = "", 0
        if warm is not None:
            if warm.x is None or not warm.success:
                raise ValueError(f"{self.net.name}: a continuation start needs a successful solve's point")
            st = warm_start(None, CONTINUATION_OPTIONS, kind="anchor", x=np.clip(warm.x, self.lbx, self.ubx),
                            lam_x=warm.lam_x, lam_g=warm.lam_g)
            options = dict(st.options, **(options or {}))
        else:
            st = self.fixed_start()
        lam = {} if st.lam_x0 is None else {"lam_x0": st.lam_x0, "lam_g0": st.lam_g0}
        if self.split:
            out = self._solve_split(st.x0, p, options, **lam)
            gen_status, gen_iterations = self._last_gen
        else:
            out = self.run(self.solver(options), x0=st.x0, p=p, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg,
                           ubg=self.ubg, **lam)
        va, vm, pg, qg = self.unpack(out.x)
        # evaluated at the returned point (IPOPT's f is 0.0 when it stops before evaluating); NaN
        # at a NaN/inf point
        value = float(self._value_fn(out.x, p)) if out.finite else float("nan")
        cost = float(self._cost_fn(out.x)) if out.finite else float("nan")
        return LagrangianResult(
            status=out.status, success=out.converged and out.finite and np.isfinite(value),
            value=value, cost=cost, vm=vm, va=va, pg=pg, qg=qg, iterations=out.iterations,
            solve_time_s=out.solve_time_s, start=st.kind, options=self.merged_options(options),
            gen_status=gen_status, gen_iterations=gen_iterations, x=out.x, lam_x=out.lam_x, lam_g=out.lam_g,
        )

    def _solve_split(self, x0, p, options, lam_x0=None, lam_g0=None):
        """Both parts from the start ``x0`` (and the multipliers, for a continuation), joined
        into one outcome: the voltage part's status unless the generator part failed (then
        ``generators_<status>``), iterations and IPOPT times summed."""
        mu = p[2 * self.nb:]
        iv, ig = self.i_v, self.i_g
        wv = {} if lam_x0 is None else {"lam_x0": lam_x0[iv], "lam_g0": lam_g0}
        wg = {} if lam_x0 is None else {"lam_x0": lam_x0[ig]}
        ov = self.v_part.run(self.v_part.solver(options), x0=x0[iv], p=mu, lbx=self.lbx[iv], ubx=self.ubx[iv],
                             lbg=self.lbg, ubg=self.ubg, **wv)
        og = self.g_part.run(self.g_part.solver(options), x0=x0[ig], p=mu, lbx=self.lbx[ig], ubx=self.ubx[ig], **wg)
        self._last_gen = (og.status, og.iterations)
        x = np.empty(self.nx)
        x[iv], x[ig] = ov.x, og.x
        lam_x = np.zeros(self.nx)
        lam_x[iv], lam_x[ig] = ov.lam_x, og.lam_x
        status = ov.status if og.converged else f"generators_{og.status}"
        return IpoptOutcome(status=status, converged=ov.converged and og.converged, x=x, lam_x=lam_x,
                            lam_g=ov.lam_g, f=ov.f + og.f, finite=ov.finite and og.finite,
                            iterations=ov.iterations + og.iterations,
                            solve_time_s=ov.solve_time_s + og.solve_time_s)

    def stationarity(self, x, pd, qd, mu_p, mu_q, lam_h, lam_x) -> np.ndarray:
        """grad_x L_mu(x) + J_h(x)' lam_h + lam_x: the KKT stationarity residual of eq. (2) with
        multipliers ``lam_h`` of its kept constraints (line, then angle rows) and ``lam_x`` of the bounds."""
        return np.asarray(self._stationarity(x, self.params(pd, qd, mu_p, mu_q), lam_h, lam_x)).ravel()


class _Part(NLPBase):
    """One part of the split solve: a given CasADi NLP dict with the Lagrangian's IPOPT options."""

    default_options = LAGRANGIAN_IPOPT_OPTIONS

    def __init__(self, net: Network, options: dict, kind: str, nlp: dict):
        super().__init__(net, options)
        self.kind, self.nlp, self.g = kind, nlp, nlp["g"]
