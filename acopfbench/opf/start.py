"""Initial points for IPOPT on the polar AC problems (ACOPF, partial Lagrangian): the flat start,
the random Gaussian start, starts at given voltages and primal-dual warm starts, with the IPOPT
options each kind of start asks for, and IPOPT's own default start (``default``: every variable at
the middle of its bounds).

A builder takes the problem it starts (an :class:`acopfbench.opf.nlp.PolarNLP`: its network, its
``pack`` of ``(va, vm, pg, qg)`` into ``x`` and its AC model) and returns a :class:`Start`;
the problem checks the start (:meth:`PolarNLP.check_start`) before IPOPT sees it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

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

#: The start names :func:`make_start` accepts.
START_KINDS = ("flat", "default", "random", "case")

#: The starts a run can pair with its method as baselines (``solver.baselines``).
BASELINE_KINDS = ("flat", "default", "random")

#: Standard deviations of the random Gaussian start (:func:`random_start`).
RANDOM_START_SIGMA: dict = {"va": 0.2, "vm": 0.05, "pg_frac": 0.25, "qg_frac": 0.25}


@dataclass
class Start:
    """An initial point for IPOPT: primal ``x0`` and optionally multipliers ``lam_x0``, ``lam_g0``."""

    kind: str
    x0: np.ndarray
    lam_x0: np.ndarray | None = None
    lam_g0: np.ndarray | None = None
    seed: int | None = None
    options: dict = field(default_factory=dict)  # IPOPT options this start asks for


class StartError(ValueError):
    """A start that cannot be handed to IPOPT (wrong length, NaN or inf)."""


def mid_range(lo, hi):
    """Middle of the bounds ``[lo, hi]``; an infinite side is replaced by 0 (or by the finite
    side where that lies beyond 0), so the result is always finite."""
    lo_f = np.where(np.isfinite(lo), lo, np.where(np.isfinite(hi), np.minimum(hi, 0.0), 0.0))
    hi_f = np.where(np.isfinite(hi), hi, np.maximum(lo_f, 0.0))
    return 0.5 * (lo_f + hi_f)


def flat_start(nlp) -> Start:
    """MATPOWER-style flat start: every angle at the reference angle, vm = 1 clipped into
    [vmin, vmax], pg and qg at the middle of their bounds (finite bounds only, else 0)."""
    net = nlp.net
    va = np.full(net.n_bus, float(net.va0[net.ref[0]]))
    va[net.ref] = net.va0[net.ref]
    vm = np.clip(1.0, net.vmin, net.vmax)
    pg = mid_range(net.pmin, net.pmax)
    qg = mid_range(net.qmin, net.qmax)
    return Start("flat", nlp.pack(va, vm, pg, qg))


def default_start(nlp) -> Start:
    """IPOPT's own default start, the point it starts from without ``x0``: every variable at the
    middle of its bounds ``[nlp.lbx, nlp.ubx]`` where both are finite (a fixed variable at its
    value), else 0 clipped into its bounds (0 where both sides are unbounded, the finite bound
    where 0 lies beyond it).  Reference angles are fixed, so they sit at the reference angle."""
    lo = np.asarray(nlp.lbx, float)
    hi = np.asarray(nlp.ubx, float)
    both = np.isfinite(lo) & np.isfinite(hi)
    with np.errstate(invalid="ignore"):
        mid = 0.5 * (lo + hi)
    x0 = np.where(both, mid, np.clip(0.0, lo, hi))
    return Start("default", x0.astype(float))


def random_start(nlp, seed: int, sigma: dict | None = None) -> Start:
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
        mid = mid_range(lo, hi)
        rngw = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
        out.append(np.clip(mid + frac * rngw * rng.standard_normal(len(mid)), lo, hi))
    return Start("random", nlp.pack(va, vm, out[0], out[1]), seed=seed)


def primal_start(nlp, vm, va, pg=None, qg=None, pd=None, qd=None, kind: str = "primal",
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


def warm_start(result=None, options: dict | None = None, kind: str = "warm", *,
               x=None, lam_x=None, lam_g=None) -> Start:
    """Primal-dual warm start from a previous solution (a :class:`acopfbench.opf.acopf.SolveResult`),
    or from arrays (x, lam_x, lam_g), with ``warm_start_init_point`` and its bound pushes
    (:data:`WARM_START_OPTIONS`, overridable)."""
    opts = dict(WARM_START_OPTIONS)
    opts.update(options or {})
    if result is not None:
        x, lam_x, lam_g = result.x, result.lam_x, result.lam_g
    return Start(kind, np.array(x, float), lam_x0=np.array(lam_x, float), lam_g0=np.array(lam_g, float),
                 options=opts)


def make_start(nlp, kind: str, seed: int | None = None, pd=None, qd=None) -> Start:
    """The start named ``kind`` (:data:`START_KINDS`): 'flat', 'default' (IPOPT's own,
    :func:`default_start`), 'random' (from ``seed``, 0 when None) or 'case' (the case file's own
    voltages and generation, vm clipped into its bounds)."""
    if kind == "flat":
        return flat_start(nlp)
    if kind == "default":
        return default_start(nlp)
    if kind == "random":
        return random_start(nlp, 0 if seed is None else seed)
    if kind == "case":
        net = nlp.net
        return primal_start(nlp, np.clip(net.vm0, net.vmin, net.vmax), net.va0, net.pg0, net.qg0, kind="case")
    raise StartError(f"unknown start {kind!r}; valid: {', '.join(repr(k) for k in START_KINDS)} or a Start object")
