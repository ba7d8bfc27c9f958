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
is created per distinct option set and cached, because CasADi fixes IPOPT's options at creation.
"""

from __future__ import annotations

import json
import re
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .formulation import ACModel, take
from .network import Network

#: IPOPT options used for every ACOPF solve unless overridden (logged with every result).
DEFAULT_IPOPT_OPTIONS: dict = {
    "tol": 1e-8,
    "constr_viol_tol": 1e-6,
    "max_iter": 1000,
    "bound_relax_factor": 0.0,  # no relaxation of the bounds: the default 1e-8 shifts case197's optimum by 3e-5
    "linear_solver": "mumps",
    "print_level": 0,
    "sb": "yes",
}

#: Options that make IPOPT honour a primal-dual start (``warm_start_init_point``) instead of
#: pushing it into the interior; used with :func:`warm_start`.
WARM_START_OPTIONS: dict = {
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-9,
    "warm_start_bound_frac": 1e-9,
    "warm_start_slack_bound_push": 1e-9,
    "warm_start_slack_bound_frac": 1e-9,
    "warm_start_mult_bound_push": 1e-9,
    "mu_init": 1e-6,
}

#: Options for a primal-only start close to the optimum: start the barrier small and push the
#: point only slightly away from its bounds.
NEAR_START_OPTIONS: dict = {"mu_init": 1e-4, "bound_push": 1e-6, "bound_frac": 1e-6}

#: Standard deviations of the random Gaussian start (:func:`random_start`).
RANDOM_START_SIGMA: dict = {"va": 0.2, "vm": 0.05, "pg_frac": 0.25, "qg_frac": 0.25}

from .tolerances import FEASIBILITY_TOL  # noqa: E402,F401  (re-exported)

_SUCCESS_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def largest_violation(*excess) -> float:
    """``max(0, largest entry)`` of arrays of constraint excesses (p.u., > 0 where violated); NaN
    when any entry is NaN (a point holding NaN or inf), never 0.0 as ``max(0.0, nan)`` would give."""
    v = np.concatenate([np.ravel(np.asarray(e, dtype=float)) for e in excess]) if excess else np.zeros(0)
    if np.any(np.isnan(v)):
        return float("nan")
    return float(max(0.0, np.max(v))) if v.size else 0.0


def lmp_mwh(lam_p: np.ndarray, base_mva: float) -> np.ndarray:
    """Convert ``lam_p`` ($/h per p.u.) to MATPOWER's ``LAM_P`` ($/MWh)."""
    return np.asarray(lam_p) / base_mva


@dataclass
class Start:
    """An initial point for IPOPT: primal ``x0`` and optionally multipliers ``lam_x0``, ``lam_g0``."""

    kind: str
    x0: np.ndarray
    lam_x0: np.ndarray | None = None
    lam_g0: np.ndarray | None = None
    seed: int | None = None
    options: dict = field(default_factory=dict)  # IPOPT options this start asks for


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


class StartError(ValueError):
    """A start that cannot be handed to IPOPT (wrong length, NaN or inf)."""


def _casadi_name(name: str) -> str:
    """A valid CasADi function name: letters, digits and single underscores, starting with a letter."""
    name = re.sub(r"_+", "_", re.sub(r"\W", "_", name)).strip("_")
    return name if name[:1].isalpha() else f"nlp_{name}"


def _options_key(options: dict) -> str:
    return json.dumps(options, sort_keys=True, default=str)


class NLPBase:
    """Common machinery of the CasADi NLPs of a network: variables, bounds, cached IPOPT solvers."""

    kind = "nlp"
    default_options = DEFAULT_IPOPT_OPTIONS

    def __init__(self, net: Network, options: dict | None = None):
        self.net = net.validate()
        # this object's IPOPT defaults: the class's, updated with ``options``
        self.default_options = {**type(self).default_options, **(options or {})}
        self.model = ACModel(net)
        nb, ng = net.n_bus, net.n_gen
        self.nb, self.ng = nb, ng
        self.i_va = slice(0, nb)
        self.i_vm = slice(nb, 2 * nb)
        self.i_pg = slice(2 * nb, 2 * nb + ng)
        self.i_qg = slice(2 * nb + ng, 2 * nb + 2 * ng)
        self.nx = 2 * nb + 2 * ng
        self.x = ca.SX.sym("x", self.nx)
        self.va, self.vm = self.x[self.i_va], self.x[self.i_vm]
        self.pg, self.qg = self.x[self.i_pg], self.x[self.i_qg]
        self.lim = np.flatnonzero(net.has_flow_limits)
        self.angl = np.flatnonzero(net.has_angle_limits)
        lbx = np.r_[np.full(nb, -np.inf), net.vmin, net.pmin, net.qmin]
        ubx = np.r_[np.full(nb, np.inf), net.vmax, net.pmax, net.qmax]
        lbx[net.ref] = ubx[net.ref] = net.va0[net.ref]
        self.lbx, self.ubx = lbx, ubx
        self._solvers: dict[str, ca.Function] = {}
        self.build_time_s = 0.0

    # --- solver cache ------------------------------------------------------------------------
    def merged_options(self, options: dict | None) -> dict:
        opts = dict(self.default_options)
        opts.update(options or {})
        return opts

    def solver(self, options: dict | None = None) -> ca.Function:
        """The IPOPT solver for this option set (created on first use, then reused)."""
        opts = self.merged_options(options)
        key = _options_key(opts)
        if key not in self._solvers:
            t0 = time.perf_counter()
            self._solvers[key] = ca.nlpsol(
                _casadi_name(f"{self.kind}_{self.net.name}"), "ipopt", self.nlp,
                {"ipopt": opts, "print_time": False, "record_time": True, "calc_lam_p": False,
                 "error_on_fail": False},
            )
            self.build_time_s += time.perf_counter() - t0
        return self._solvers[key]

    # --- starts ----------------------------------------------------------------------------------
    def pack(self, va, vm, pg, qg) -> np.ndarray:
        return np.r_[va, vm, pg, qg].astype(float)

    def unpack(self, x):
        x = np.asarray(x, float).ravel()
        return x[self.i_va], x[self.i_vm], x[self.i_pg], x[self.i_qg]

    def check_start(self, start: Start) -> None:
        """Refuse a start IPOPT must not see: wrong lengths, NaN or inf (raises :class:`StartError`)."""
        x0 = np.asarray(start.x0, float).ravel()
        if x0.shape != (self.nx,):
            raise StartError(f"{self.net.name}: start '{start.kind}' has {x0.size} entries, expected {self.nx} "
                             f"(va, vm: {self.nb} each; pg, qg: {self.ng} each)")
        if not np.all(np.isfinite(x0)):
            bad = np.flatnonzero(~np.isfinite(x0))[:5].tolist()
            raise StartError(f"{self.net.name}: start '{start.kind}' has NaN or inf at positions {bad}")
        for name, lam, n in (("lam_x0", start.lam_x0, self.nx), ("lam_g0", start.lam_g0, self.ng_constraints)):
            if lam is None:
                continue
            lam = np.asarray(lam, float).ravel()
            if lam.shape != (n,):
                raise StartError(f"{self.net.name}: start '{start.kind}' {name} has {lam.size} entries, expected {n}")
            if not np.all(np.isfinite(lam)):
                raise StartError(f"{self.net.name}: start '{start.kind}' {name} has NaN or inf entries")

    @property
    def ng_constraints(self) -> int:
        return int(self.g.numel())


class ACOPF(NLPBase):
    """The ACOPF of one network, built once; :meth:`solve` solves it for given loads and start."""

    kind = "acopf"

    def __init__(self, net: Network, va_bounds: tuple[float, float] | None = None, options: dict | None = None):
        t0 = time.perf_counter()
        super().__init__(net, options)
        self.pd_sym = ca.SX.sym("pd", net.n_bus)
        self.qd_sym = ca.SX.sym("qd", net.n_bus)
        m = self.model
        flows = m.branch_flows(self.vm, self.va)
        gp, gq = m.balance(self.vm, self.va, self.pg, self.qg, self.pd_sym, self.qd_sym, flows)
        pf, qf, pt, qt = flows
        lim, angl = self.lim, self.angl
        sf = take(pf, lim) ** 2 + take(qf, lim) ** 2
        st = take(pt, lim) ** 2 + take(qt, lim) ** 2
        ang = take(self.va, net.f_bus[angl]) - take(self.va, net.t_bus[angl])
        self.g = ca.vertcat(gp, gq, sf, st, ang)
        rate2 = net.rate_a[self.lim] ** 2
        self.lbg = np.r_[np.zeros(2 * self.nb), np.full(2 * len(lim), -np.inf), net.angmin[angl]]
        self.ubg = np.r_[np.zeros(2 * self.nb), rate2, rate2, net.angmax[angl]]
        self.n_lim, self.n_ang = len(lim), len(angl)
        self.f = m.cost(self.pg)
        if va_bounds is not None:
            lo, hi = va_bounds
            free = np.setdiff1d(np.arange(self.nb), net.ref)
            self.lbx[free], self.ubx[free] = lo, hi
        self.nlp = {"x": self.x, "p": ca.vertcat(self.pd_sym, self.qd_sym), "f": self.f, "g": self.g}
        self._eval = ca.Function("acopf_eval", [self.x, self.nlp["p"]], [self.f, self.g])
        self.build_time_s = time.perf_counter() - t0
        self.solver()  # build the default solver now so that build and solve times stay apart

    # --- loads -------------------------------------------------------------------------------
    def loads(self, pd=None, qd=None):
        return self.net.check_loads(pd, qd)

    # --- evaluation --------------------------------------------------------------------------
    def violation(self, x, pd, qd) -> float:
        """Largest violation (p.u.) of the constraints and bounds at ``x``: balance residuals,
        flow limits as |S| - rate, angle limits, variable bounds; NaN where ``x`` holds NaN or inf
        (:func:`largest_violation`)."""
        f, g = self._eval(x, np.r_[pd, qd])
        g = np.asarray(g).ravel()
        x = np.asarray(x).ravel()
        nb2 = 2 * self.nb
        viol = [np.abs(g[:nb2])]
        if self.n_lim:
            s = np.sqrt(np.maximum(g[nb2:nb2 + 2 * self.n_lim], 0.0))
            viol.append(s - np.sqrt(self.ubg[nb2:nb2 + 2 * self.n_lim]))
        if self.n_ang:
            a = g[nb2 + 2 * self.n_lim:]
            viol += [self.lbg[nb2 + 2 * self.n_lim:] - a, a - self.ubg[nb2 + 2 * self.n_lim:]]
        with np.errstate(invalid="ignore"):  # inf - inf at an infinite point: NaN, reported as such
            viol += [self.lbx - x, x - self.ubx]
        return largest_violation(*viol)

    def objective(self, pg) -> float:
        return self.net.total_cost(pg)

    # --- solve ---------------------------------------------------------------------------------
    def solve(self, pd=None, qd=None, start: Start | str = "flat", options: dict | None = None,
              seed: int | None = None) -> SolveResult:
        """Solve for loads (pd, qd) (p.u.; nominal when None) from ``start`` ('flat', 'random',
        or a :class:`Start`), with IPOPT ``options`` on top of :data:`DEFAULT_IPOPT_OPTIONS` and
        of those the start asks for."""
        pd, qd = self.loads(pd, qd)
        if isinstance(start, str):
            start = make_start(self, start, seed=seed, pd=pd, qd=qd)
        self.check_start(start)
        opts = dict(start.options)
        opts.update(options or {})
        solver = self.solver(opts)
        args = {"x0": start.x0, "p": np.r_[pd, qd], "lbx": self.lbx, "ubx": self.ubx,
                "lbg": self.lbg, "ubg": self.ubg}
        if start.lam_x0 is not None:
            args["lam_x0"] = start.lam_x0
        if start.lam_g0 is not None:
            args["lam_g0"] = start.lam_g0
        sol = solver(**args)
        return self._result(sol, solver.stats(), pd, qd, start, self.merged_options(opts))

    def _result(self, sol, stats, pd, qd, start, opts) -> SolveResult:
        x = np.asarray(sol["x"]).ravel()
        lam_g = np.asarray(sol["lam_g"]).ravel()
        lam_x = np.asarray(sol["lam_x"]).ravel()
        va, vm, pg, qg = self.unpack(x)
        nb, nl = self.nb, self.n_lim
        status = str(stats.get("return_status", "unknown"))
        finite = bool(np.all(np.isfinite(x)))
        # objective and violation evaluated at the returned point (IPOPT's own f is 0.0 when it
        # stops before evaluating, Invalid_Number_Detected); where the point or its constraint
        # values hold NaN/inf, both are NaN
        viol = self.violation(x, pd, qd) if finite else float("nan")
        objective = float(self._eval(x, np.r_[pd, qd])[0]) if np.isfinite(viol) else float("nan")
        success = (status in _SUCCESS_STATUSES and finite and np.isfinite(objective)
                   and viol <= FEASIBILITY_TOL)
        return SolveResult(
            case=self.net.name, status=status, success=success,
            objective=objective,
            vm=vm, va=va, pg=pg, qg=qg,
            lam_p=lam_g[:nb], lam_q=lam_g[nb:2 * nb],
            mu_sf=lam_g[2 * nb:2 * nb + nl], mu_st=lam_g[2 * nb + nl:2 * nb + 2 * nl],
            mu_ang=lam_g[2 * nb + 2 * nl:],
            mu_vm=lam_x[self.i_vm], mu_pg=lam_x[self.i_pg], mu_qg=lam_x[self.i_qg],
            iterations=int(stats.get("iter_count", -1)),
            solve_time_s=float(stats.get("t_wall_total", np.nan)),
            build_time_s=self.build_time_s,
            start=start.kind, options=dict(opts), max_violation=viol, pd=pd, qd=qd,
            x=x, lam_x=lam_x, lam_g=lam_g,
        )


# ------------------------------------------------------------------------------------------------
# Starts
# ------------------------------------------------------------------------------------------------

def flat_start(nlp: NLPBase) -> Start:
    """MATPOWER-style flat start: every angle at the reference angle, vm = 1 clipped into
    [vmin, vmax], pg and qg at the middle of their bounds (finite bounds only, else 0)."""
    net = nlp.net
    va = np.full(net.n_bus, float(net.va0[net.ref[0]]))
    va[net.ref] = net.va0[net.ref]
    vm = np.clip(1.0, net.vmin, net.vmax)
    pg = _mid(net.pmin, net.pmax)
    qg = _mid(net.qmin, net.qmax)
    return Start("flat", nlp.pack(va, vm, pg, qg))


def _mid(lo, hi):
    lo_f = np.where(np.isfinite(lo), lo, np.where(np.isfinite(hi), np.minimum(hi, 0.0), 0.0))
    hi_f = np.where(np.isfinite(hi), hi, np.maximum(lo_f, 0.0))
    return 0.5 * (lo_f + hi_f)


def random_start(nlp: NLPBase, seed: int, sigma: dict | None = None) -> Start:
    """Random Gaussian start (the paper's 39-bus comparison), reproducible from ``seed``:

    ``va_i ~ N(va_ref, 0.2^2)`` rad (reference angles fixed), ``vm_i ~ N(1, 0.05^2)`` clipped to
    [vmin, vmax], ``pg_g ~ N(mid_g, (0.25 range_g)^2)`` and likewise ``qg_g``, clipped to their
    bounds (:data:`RANDOM_START_SIGMA` holds the standard deviations)."""
    s = dict(RANDOM_START_SIGMA)
    s.update(sigma or {})
    net = nlp.net
    rng = np.random.default_rng(seed)
    va = float(net.va0[net.ref[0]]) + s["va"] * rng.standard_normal(net.n_bus)
    va[net.ref] = net.va0[net.ref]
    vm = np.clip(1.0 + s["vm"] * rng.standard_normal(net.n_bus), net.vmin, net.vmax)
    out = []
    for lo, hi, frac in ((net.pmin, net.pmax, s["pg_frac"]), (net.qmin, net.qmax, s["qg_frac"])):
        mid = _mid(lo, hi)
        rngw = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
        out.append(np.clip(mid + frac * rngw * rng.standard_normal(len(mid)), lo, hi))
    return Start("random", nlp.pack(va, vm, out[0], out[1]), seed=seed)


def primal_start(nlp: NLPBase, vm, va, pg=None, qg=None, pd=None, qd=None, kind: str = "primal",
                 options: dict | None = None) -> Start:
    """Start at voltages (vm, va); pg, qg completed from the power-flow equations when not given
    (:meth:`ACModel.complete_generation`, at loads pd, qd, nominal when None)."""
    net = nlp.net
    vm = np.asarray(vm, float).ravel()
    va = np.asarray(va, float).ravel()
    for name, v in (("vm", vm), ("va", va)):
        if v.shape != (net.n_bus,):
            raise StartError(f"{net.name}: start '{kind}' {name} has {v.size} entries, expected {net.n_bus}")
        if not np.all(np.isfinite(v)):
            raise StartError(f"{net.name}: start '{kind}' {name} has NaN or inf entries")
    va = va.copy()
    va[net.ref] = net.va0[net.ref]
    if pg is None or qg is None:
        pd = net.pd if pd is None else pd
        qd = net.qd if qd is None else qd
        pgc, qgc = nlp.model.complete_generation(vm, va, pd, qd)
        pg = pgc if pg is None else pg
        qg = qgc if qg is None else qg
    return Start(kind, nlp.pack(va, vm, pg, qg), options=dict(options or {}))


def warm_start(result: SolveResult | None = None, options: dict | None = None, kind: str = "warm", *,
               x=None, lam_x=None, lam_g=None) -> Start:
    """Primal-dual warm start from a previous solution, or from arrays (x, lam_x, lam_g), with
    ``warm_start_init_point`` and its bound pushes (:data:`WARM_START_OPTIONS`, overridable)."""
    opts = dict(WARM_START_OPTIONS)
    opts.update(options or {})
    if result is not None:
        x, lam_x, lam_g = result.x, result.lam_x, result.lam_g
    return Start(kind, np.array(x, float), lam_x0=np.array(lam_x, float), lam_g0=np.array(lam_g, float),
                 options=opts)


def make_start(nlp: NLPBase, kind: str, seed: int | None = None, pd=None, qd=None) -> Start:
    if kind == "flat":
        return flat_start(nlp)
    if kind == "random":
        return random_start(nlp, 0 if seed is None else seed)
    if kind == "case":
        net = nlp.net
        return primal_start(nlp, np.clip(net.vm0, net.vmin, net.vmax), net.va0, net.pg0, net.qg0, kind="case")
    raise StartError(f"unknown start {kind!r}; valid: 'flat', 'random', 'case' or a Start object")
