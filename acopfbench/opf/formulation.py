"""AC power-flow expressions in polar form, written once for numpy arrays, CasADi symbols and torch
tensors (batch-first: ``(..., n_bus)``; the label-free learner's loss, through
:meth:`ACModel.with_arrays`).

For branch ``l`` from bus ``f`` to bus ``t`` with two-port admittances ``y.. = g.. + j b..``
(:meth:`Network.branch_admittances`) and ``d = va_f - va_t``, the flows into the branch (p.u.) are

    pf = g_ff vf^2 + vf vt ( g_ft cos d + b_ft sin d)      qf = -b_ff vf^2 + vf vt ( g_ft sin d - b_ft cos d)
    pt = g_tt vt^2 + vf vt ( g_tf cos d - b_tf sin d)      qt = -b_tt vt^2 + vf vt (-g_tf sin d - b_tf cos d)

i.e. ``S_f = V_f conj(y_ff V_f + y_ft V_t)`` (the paper's eq. 1d-1e with tap ratios, phase shifts
and line charging as MATPOWER models them).  The net injection of bus ``i`` into the network is
``P_i(V) = sum_{l: f=i} pf_l + sum_{l: t=i} pt_l + gs_i vm_i^2`` (and ``Q_i = ... - bs_i vm_i^2``),
and power balance (eq. 1b-1c) is ``P_i(V) + pd_i - sum_{g at i} pg_g = 0``: the sign convention of
MATPOWER's ``g(x) = Sbus(V) + Sd - Cg Sg``, so its multiplier is the locational marginal price.

Besides the expressions, the constraint templates every problem assembles from (PowerModels keeps
them apart from the problems in the same way): the thermal rows ``|S|^2 <= rate_a^2``
(:func:`thermal_rows`, :func:`thermal_bounds`), the angle-difference rows ``va_f - va_t``
(:func:`angle_difference_rows`, :func:`angle_difference_limits`), the box on the free angles
(:func:`bound_free_angles`), the polynomial cost (:func:`cost_expression`; weighted by the generators'
statuses, :func:`weighted_cost_expression`) and the measure of a
point's constraint excess (:func:`largest_violation`).
"""

from __future__ import annotations

import copy
import sys

import casadi as ca
import numpy as np
import scipy.sparse as sp

from acopfbench.grid.network import Network


def _is_symbolic(x) -> bool:
    return isinstance(x, (ca.SX, ca.MX))


def _is_torch(x) -> bool:
    """A torch tensor (recognised by its type's module: this module never imports torch)."""
    return type(x).__module__.startswith("torch")


def _lib(*xs):
    """The array library of the operands: CasADi for a symbol, torch for a tensor, else numpy."""
    if any(_is_symbolic(x) for x in xs):
        return ca
    if any(_is_torch(x) for x in xs):
        return sys.modules["torch"]
    return np


def _apply(m, v):
    """``m @ v`` for a matrix ``m`` and a vector ``v``; for torch the batch-first ``v @ m.T``."""
    return v @ m.T if _is_torch(v) else m @ v


def take(v, idx):
    """Entries ``v[idx]`` of a vector as a column of ``len(idx)`` entries, numpy or CasADi.

    CasADi indexes a 1x1 matrix by a list as a *row* (``x[[]]`` is 1x0, ``x[[0, 0]]`` is 1x2),
    so on a network with one branch, one bus pair or one generator a plain ``x[idx]`` has the
    wrong shape (the 2-bus WB2 crashed the SOC relaxation with "x is 0x1, while y is 1x0"); this
    always returns an ``(len(idx), 1)`` column for CasADi and a 1-D array for numpy."""
    idx = np.asarray(idx, dtype=int).ravel()
    if _is_torch(v):
        return v[..., sys.modules["torch"].as_tensor(idx, device=v.device)]
    if not _is_symbolic(v):
        return v[idx]
    return ca.reshape(v[idx.tolist()], len(idx), 1)


def to_dm(m: sp.spmatrix) -> ca.DM:
    """CasADi DM of a scipy sparse matrix, in the canonical column storage CasADi requires
    (duplicates summed, row indices sorted within each column)."""
    m = sp.csc_matrix(m, dtype=float, copy=True)
    m.sum_duplicates()
    m.sort_indices()
    return ca.DM(ca.Sparsity(m.shape[0], m.shape[1], m.indptr.tolist(), m.indices.tolist()), m.data.tolist())


class ACModel:
    """The constant part of the AC model of one network (admittances, incidence) and its equations."""

    def __init__(self, net: Network):
        self.net = net
        yff, yft, ytf, ytt = net.branch_admittances()
        self.gff, self.bff = yff.real, yff.imag
        self.gft, self.bft = yft.real, yft.imag
        self.gtf, self.btf = ytf.real, ytf.imag
        self.gtt, self.btt = ytt.real, ytt.imag
        self.cf, self.ct, self.cg = net.incidence()
        self.cft = sp.csr_matrix(self.cf.T)
        self.ctt = sp.csr_matrix(self.ct.T)
        self.gs, self.bs = net.gs, net.bs
        self.cost_coef = net.cost
        self._dm = None

    #: the constant arrays of the model (:meth:`with_arrays` converts them)
    ARRAYS = ("gff", "bff", "gft", "bft", "gtf", "btf", "gtt", "btt", "gs", "bs", "cost_coef")
    MATRICES = ("cft", "ctt", "cg")

    def with_arrays(self, convert) -> "ACModel":
        """A copy whose constants are ``convert(a)`` of each numpy array (the incidence matrices
        dense first): ``convert = lambda a: torch.as_tensor(a, dtype=torch.float64)`` gives the
        model whose equations take batch-first torch tensors, differentiable by autograd."""
        twin = copy.copy(self)
        for name in self.ARRAYS:
            setattr(twin, name, convert(np.asarray(getattr(self, name), float)))
        for name in self.MATRICES:
            setattr(twin, name, convert(np.asarray(getattr(self, name).toarray(), float)))
        twin._dm = None
        return twin

    def _mats(self, symbolic: bool):
        if not symbolic:  # numpy (scipy sparse) or, in a :meth:`with_arrays` copy, the converted ones
            return self.cft, self.ctt, self.cg
        if self._dm is None:
            self._dm = (to_dm(self.cft), to_dm(self.ctt), to_dm(self.cg))
        return self._dm

    def branch_flows(self, vm, va):
        """(pf, qf, pt, qt), each (n_branch,), p.u., for voltages ``vm`` (p.u.) and angles ``va`` (rad)."""
        lib = _lib(vm, va)
        f, t = self.net.f_bus, self.net.t_bus
        vf, vt = take(vm, f), take(vm, t)
        d = take(va, f) - take(va, t)
        c, s = lib.cos(d), lib.sin(d)
        vv = vf * vt
        pf = self.gff * vf**2 + vv * (self.gft * c + self.bft * s)
        qf = -self.bff * vf**2 + vv * (self.gft * s - self.bft * c)
        pt = self.gtt * vt**2 + vv * (self.gtf * c - self.btf * s)
        qt = -self.btt * vt**2 + vv * (-self.gtf * s - self.btf * c)
        return pf, qf, pt, qt

    def bus_injections(self, vm, va, flows=None):
        """Net (p, q) injected by each bus into the network and its shunt, (n_bus,) each, p.u."""
        symbolic = _is_symbolic(vm) or _is_symbolic(va)
        cft, ctt, _ = self._mats(symbolic)
        pf, qf, pt, qt = flows if flows is not None else self.branch_flows(vm, va)
        p = _apply(cft, pf) + _apply(ctt, pt) + self.gs * vm**2
        q = _apply(cft, qf) + _apply(ctt, qt) - self.bs * vm**2
        return p, q

    def gen_injections(self, pg, qg):
        """Generator output summed per bus, (n_bus,) each."""
        symbolic = _is_symbolic(pg) or _is_symbolic(qg)
        _, _, cg = self._mats(symbolic)
        return _apply(cg, pg), _apply(cg, qg)

    def balance(self, vm, va, pg, qg, pd, qd, flows=None):
        """Power-balance residuals (gp, gq) = (P(V) + pd - Cg pg, Q(V) + qd - Cg qg), eq. 1b-1c."""
        p, q = self.bus_injections(vm, va, flows)
        pgb, qgb = self.gen_injections(pg, qg)
        return p + pd - pgb, q + qd - qgb

    def cost(self, pg):
        """Total generation cost sum_g c_g(pg_g) ($/h), polynomial in p.u. output (eq. 1a)."""
        if _is_torch(pg):  # batch-first: one cost per row
            return sum(self.cost_coef[:, k] * pg**k for k in range(self.cost_coef.shape[1])).sum(-1)
        if not _is_symbolic(pg):
            return self.net.total_cost(pg)
        return cost_expression(self.net.cost, pg)

    def complete_generation(self, vm, va, pd, qd):
        """pg, qg that close the power balance at (vm, va): each bus's required generation
        ``P_i(V) + pd_i`` (and ``Q_i(V) + qd_i``) shared among its generators by MATPOWER's rule
        (:func:`split_by_range`).  Buses without generators keep their mismatch."""
        p, q = self.bus_injections(np.asarray(vm, float), np.asarray(va, float))
        net = self.net
        pg = split_by_range(net.gen_bus, net.n_bus, net.pmin, net.pmax, p + pd)
        qg = split_by_range(net.gen_bus, net.n_bus, net.qmin, net.qmax, q + qd)
        return pg, qg


def cost_expression(coef: np.ndarray, pg, constant=None):
    """``constant + sum_k c_k' pg^k`` ($/h) for cost coefficients ``coef`` (n_gen x degree+1, $/h
    per p.u.^k, column k the coefficient of ``pg^k``) and symbolic outputs ``pg`` (p.u.); a column
    of zeros adds no term.  ``constant`` is the summed constant costs, by default summed in
    CasADi's order; the SOC relaxation passes numpy's sum (its summation order since it was
    written, kept so that its bounds stay bit-identical)."""
    total = ca.sum1(ca.DM(coef[:, 0])) if constant is None else constant
    for k in range(1, coef.shape[1]):
        if np.any(coef[:, k] != 0):
            total = total + ca.dot(ca.DM(coef[:, k]), pg**k)
    return total


def weighted_cost_expression(coef: np.ndarray, pg, on):
    """``sum_g on_g c_g(pg_g)`` ($/h): the polynomial cost of :func:`cost_expression` with each
    generator's terms, its constant included, weighted by the symbol ``on_g`` (its status: 1 in
    service, 0 out, whose cost then vanishes as MATPOWER drops the generator)."""
    total = ca.dot(ca.DM(coef[:, 0]), on)
    for k in range(1, coef.shape[1]):
        if np.any(coef[:, k] != 0):
            total = total + ca.dot(ca.DM(coef[:, k]), on * pg**k)
    return total


def thermal_rows(pf, qf, pt, qt):
    """The thermal rows ``(pf^2 + qf^2, pt^2 + qt^2)`` (p.u.^2) of the branches whose flows are
    given (eq. 1i), bounded by :func:`thermal_bounds`."""
    return pf ** 2 + qf ** 2, pt ** 2 + qt ** 2


def thermal_bounds(net: Network, lim: np.ndarray):
    """Bounds ``(lbg, ubg)`` of the rows of :func:`thermal_rows` on branches ``lim``, from end then
    to end: ``-inf <= |S|^2 <= rate_a^2``."""
    rate2 = net.rate_a[lim] ** 2
    return np.full(2 * len(lim), -np.inf), np.r_[rate2, rate2]


def angle_difference_limits(net: Network, bound: float | None = None):
    """``(rows, lo, hi)``: the branches that get an angle-difference row and its limits (rad).
    Without ``bound``, the angle-limited branches (MATPOWER's rule) with their own limits; with
    it, every branch, its limits intersected with ``[-bound, bound]``."""
    if bound is None:
        rows = np.flatnonzero(net.has_angle_limits)
        return rows, net.angmin[rows], net.angmax[rows]
    return np.arange(net.n_branch), np.maximum(net.angmin, -bound), np.minimum(net.angmax, bound)


def angle_difference_rows(va, net: Network, rows: np.ndarray):
    """``va_f - va_t`` (rad) of branches ``rows``, a column of ``len(rows)`` entries."""
    return take(va, net.f_bus[rows]) - take(va, net.t_bus[rows])


def bound_free_angles(net: Network, lbx: np.ndarray, ubx: np.ndarray, i_va: slice, bounds) -> None:
    """Box ``bounds = (lo, hi)`` (rad) on every non-reference angle, written into the variable
    bounds ``lbx``, ``ubx`` (angles at positions ``i_va``); nothing when ``bounds`` is None."""
    if bounds is None:
        return
    free = np.setdiff1d(np.arange(net.n_bus), net.ref) + i_va.start
    lbx[free], ubx[free] = bounds


def largest_violation(*excess) -> float:
    """``max(0, largest entry)`` of arrays of constraint excesses (p.u., > 0 where violated); NaN
    when any entry is NaN (a point holding NaN or inf), never 0.0 as ``max(0.0, nan)`` would give."""
    v = np.concatenate([np.ravel(np.asarray(e, dtype=float)) for e in excess]) if excess else np.zeros(0)
    if np.any(np.isnan(v)):
        return float("nan")
    return float(max(0.0, np.max(v))) if v.size else 0.0


def split_by_range(gen_bus: np.ndarray, n_bus: int, lo: np.ndarray, hi: np.ndarray, total: np.ndarray) -> np.ndarray:
    """Per-generator outputs (n_gen,) that sum, per bus, to ``total`` (n_bus,), MATPOWER's
    ``pfsoln`` rule: at a bus whose generators all have finite limits every generator sits at the
    same fraction of its range, ``x_g = lo_g + (total_b - Lo_b) (hi_g - lo_g) / (Hi_b - Lo_b)``
    with ``Lo_b = sum lo_g``, so a generator leaves its limits only when the bus total leaves the
    bus's; where all ranges at the bus are zero the excess ``total_b - Lo_b`` is shared equally;
    where any limit at the bus is infinite, ``total_b`` itself is shared equally."""
    gb = np.asarray(gen_bus)
    total = np.asarray(total, float)
    finite = np.isfinite(lo) & np.isfinite(hi)
    lo_f = np.where(finite, lo, 0.0)
    rng = np.where(finite, hi - lo, 0.0)
    cnt = np.maximum(np.bincount(gb, minlength=n_bus), 1)
    n_inf = np.bincount(gb, weights=(~finite).astype(float), minlength=n_bus)
    lo_b = np.bincount(gb, weights=lo_f, minlength=n_bus)
    rng_b = np.bincount(gb, weights=rng, minlength=n_bus)
    excess = total - lo_b
    share = np.where(rng_b > 0, excess / np.where(rng_b > 0, rng_b, 1.0), 0.0)[gb] * rng
    share = np.where((rng_b > 0)[gb], share, (excess / cnt)[gb])
    return np.where((n_inf > 0)[gb], (total / cnt)[gb], lo_f + share)
