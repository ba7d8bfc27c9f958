"""AC power-flow expressions in polar form, written once for numpy arrays and CasADi symbols.

For branch ``l`` from bus ``f`` to bus ``t`` with two-port admittances ``y.. = g.. + j b..``
(:meth:`Network.branch_admittances`) and ``d = va_f - va_t``, the flows into the branch (p.u.) are

    pf = g_ff vf^2 + vf vt ( g_ft cos d + b_ft sin d)      qf = -b_ff vf^2 + vf vt ( g_ft sin d - b_ft cos d)
    pt = g_tt vt^2 + vf vt ( g_tf cos d - b_tf sin d)      qt = -b_tt vt^2 + vf vt (-g_tf sin d - b_tf cos d)

i.e. ``S_f = V_f conj(y_ff V_f + y_ft V_t)`` (the paper's eq. 1d-1e with tap ratios, phase shifts
and line charging as MATPOWER models them).  The net injection of bus ``i`` into the network is
``P_i(V) = sum_{l: f=i} pf_l + sum_{l: t=i} pt_l + gs_i vm_i^2`` (and ``Q_i = ... - bs_i vm_i^2``),
and power balance (eq. 1b-1c) is ``P_i(V) + pd_i - sum_{g at i} pg_g = 0``: the sign convention of
MATPOWER's ``g(x) = Sbus(V) + Sd - Cg Sg``, so its multiplier is the locational marginal price.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse as sp

from .network import Network


def _is_symbolic(x) -> bool:
    return isinstance(x, (ca.SX, ca.MX))


def take(v, idx):
    """Entries ``v[idx]`` of a vector as a column of ``len(idx)`` entries, numpy or CasADi.

    CasADi indexes a 1x1 matrix by a list as a *row* (``x[[]]`` is 1x0, ``x[[0, 0]]`` is 1x2),
    so on a network with one branch, one bus pair or one generator a plain ``x[idx]`` has the
    wrong shape (the 2-bus WB2 crashed the SOC relaxation with "x is 0x1, while y is 1x0"); this
    always returns an ``(len(idx), 1)`` column for CasADi and a 1-D array for numpy."""
    idx = np.asarray(idx, dtype=int).ravel()
    if not _is_symbolic(v):
        return v[idx]
    return ca.reshape(v[idx.tolist()], len(idx), 1)


def _to_dm(m: sp.spmatrix) -> ca.DM:
    m = sp.csc_matrix(m, copy=True)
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
        self._dm = None

    def _mats(self, symbolic: bool):
        if not symbolic:
            return self.cft, self.ctt, self.cg
        if self._dm is None:
            self._dm = (_to_dm(self.cft), _to_dm(self.ctt), _to_dm(self.cg))
        return self._dm

    def branch_flows(self, vm, va):
        """(pf, qf, pt, qt), each (n_branch,), p.u., for voltages ``vm`` (p.u.) and angles ``va`` (rad)."""
        lib = ca if _is_symbolic(vm) or _is_symbolic(va) else np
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
        p = cft @ pf + ctt @ pt + self.net.gs * vm**2
        q = cft @ qf + ctt @ qt - self.net.bs * vm**2
        return p, q

    def gen_injections(self, pg, qg):
        """Generator output summed per bus, (n_bus,) each."""
        symbolic = _is_symbolic(pg) or _is_symbolic(qg)
        _, _, cg = self._mats(symbolic)
        return cg @ pg, cg @ qg

    def balance(self, vm, va, pg, qg, pd, qd, flows=None):
        """Power-balance residuals (gp, gq) = (P(V) + pd - Cg pg, Q(V) + qd - Cg qg), eq. 1b-1c."""
        p, q = self.bus_injections(vm, va, flows)
        pgb, qgb = self.gen_injections(pg, qg)
        return p + pd - pgb, q + qd - qgb

    def cost(self, pg):
        """Total generation cost sum_g c_g(pg_g) ($/h), polynomial in p.u. output (eq. 1a)."""
        coef = self.net.cost
        if not _is_symbolic(pg):
            return self.net.total_cost(pg)
        total = ca.sum1(ca.DM(coef[:, 0]))
        for k in range(1, coef.shape[1]):
            if np.any(coef[:, k] != 0):
                total = total + ca.dot(ca.DM(coef[:, k]), pg**k)
        return total

    def complete_generation(self, vm, va, pd, qd):
        """pg, qg that close the power balance at (vm, va): each bus's required generation
        ``P_i(V) + pd_i`` (and ``Q_i(V) + qd_i``) shared among its generators by MATPOWER's rule
        (:func:`split_by_range`).  Buses without generators keep their mismatch."""
        p, q = self.bus_injections(np.asarray(vm, float), np.asarray(va, float))
        net = self.net
        pg = split_by_range(net.gen_bus, net.n_bus, net.pmin, net.pmax, p + pd)
        qg = split_by_range(net.gen_bus, net.n_bus, net.qmin, net.qmax, q + qd)
        return pg, qg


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
