"""Global optimality by spatial branch-and-bound: the ACOPF in rectangular voltages as a nonconvex
QCQP, solved by SCIP (through ``pyscipopt``, an optional dependency: ``pip install acopfbench[global]``).

With ``V = e + j f`` every quantity of the polar ACOPF (eq. 1 as :mod:`acopfbench.opf.acopf`
models it) is a quadratic of ``(e, f)``:

* ``W = V V^*`` lifted on the diagonal and the branches' bus pairs (``c_ii = e_i^2 + f_i^2`` in
  ``[vmin^2, vmax^2]``; ``c_ab + j s_ab = V_a conj(V_b)``), with the valid cone
  ``c_ab^2 + s_ab^2 <= c_aa c_bb``, so that every constraint below is linear in W;
* power balance ``Cg pg - pd = Re(V conj(Ybus V))``, likewise Q (Ybus with shunts, taps, shifts);
* branch flows ``p + j q = V_f conj((Yf V)_f)`` at both ends as auxiliary variables, with
  ``p^2 + q^2 <= rateA^2`` (convex);
* angle differences ``va_f - va_t`` in ``[angmin, angmax]`` with both limits inside (-90, 90) deg:
  ``Re W >= 0`` and ``tan(angmin) Re W <= Im W <= tan(angmax) Re W`` for ``W = V_f conj(V_t)``;
* the reference angle: ``f_ref = 0`` (the cost does not depend on a common rotation);
* the cost, polynomial of degree <= 2 in pg, through an epigraph variable.

An angle limit that this form cannot state exactly (one side infinite, or beyond +-90 deg) is
dropped and named in :attr:`GlobalResult.relaxed`: the problem solved is then a relaxation, so the
bound SCIP proves is still a valid lower bound on the ACOPF.  The best optimum known (discovery's)
is given to SCIP as a start, and a convex relaxation's bound (SOC or chordal SDP) as a cut on the
cost.  The lower bound holds to SCIP's feasibility tolerance (1e-6 by default).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from acopfbench.core.errors import CertificateError

#: A gap (upper - lower) / upper at most this counts as a proof of global optimality.
GLOBAL_GAP = 1e-6


@dataclass
class GlobalResult:
    """SCIP's outcome: status, proved lower bound, best cost found, relative gap, time, nodes."""

    case: str
    status: str
    lower_bound: float
    upper_bound: float
    gap: float
    time_s: float
    nodes: int
    scip_version: str
    time_limit_s: float
    relaxed: list[str] = field(default_factory=list)

    @property
    def proved(self) -> bool:
        """Whether the best cost is proved globally optimal (gap at most :data:`GLOBAL_GAP`)."""
        return bool(np.isfinite(self.gap) and self.gap <= GLOBAL_GAP)

    def as_dict(self) -> dict:
        return asdict(self) | {"proved": self.proved}


def _scip():
    try:
        import pyscipopt
    except ImportError:
        raise CertificateError("the global solver needs pyscipopt (SCIP): pip install 'acopfbench[global]'") from None
    return pyscipopt


def _check_costs(net) -> None:
    if net.cost.shape[1] > 3 and np.any(net.cost[:, 3:] != 0):
        raise CertificateError(f"{net.name}: the global solver takes costs of degree <= 2 in pg "
                               f"(this network's gencost has degree {net.cost.shape[1] - 1})")


class _Model:
    """The rectangular QCQP of one network at one load, built in SCIP."""

    def __init__(self, net, pd, qd, lower: float | None):
        scip = _scip()
        _check_costs(net)
        self.net, self.relaxed = net, []
        m = self.m = scip.Model(f"acopf_{net.name}")
        m.hideOutput()
        nb, ng = net.n_bus, net.n_gen
        self.e = [m.addVar(f"e{i}", lb=-net.vmax[i], ub=net.vmax[i]) for i in range(nb)]
        self.f = [m.addVar(f"f{i}", lb=-net.vmax[i], ub=net.vmax[i]) for i in range(nb)]
        self.pg = [m.addVar(f"pg{g}", lb=net.pmin[g], ub=net.pmax[g]) for g in range(ng)]
        self.qg = [m.addVar(f"qg{g}", lb=net.qmin[g], ub=net.qmax[g]) for g in range(ng)]
        self._lift()
        self._reference()
        self._balance(pd, qd)
        self.flows = self._flows()
        self._angles()
        self.z = self._cost(lower)

    def _reference(self) -> None:
        net, m = self.net, self.m
        r0 = int(net.ref[0])
        m.addCons(self.f[r0] == 0)
        m.addCons(self.e[r0] >= 0)
        for r in net.ref[1:]:  # further references keep their angle relative to the first
            th = float(net.va0[r] - net.va0[r0])
            m.addCons(np.cos(th) * self.f[int(r)] - np.sin(th) * self.e[int(r)] == 0)

    def _lift(self) -> None:
        """``W = V V^*`` on the diagonal and on every branch's bus pair: ``c_ii = |V_i|^2`` in
        ``[vmin^2, vmax^2]``, ``c_ab + j s_ab = V_a conj(V_b)``, each defined by its bilinear
        equality in (e, f), with the valid cone ``c_ab^2 + s_ab^2 <= c_aa c_bb`` (the SOC
        relaxation, so SCIP's root relaxation is at least as tight as Jabr's)."""
        net, m = self.net, self.m
        self.c, self.s = {}, {}
        for i in range(net.n_bus):
            c = m.addVar(f"c{i}", lb=net.vmin[i] ** 2, ub=net.vmax[i] ** 2)
            m.addCons(c == self.e[i] * self.e[i] + self.f[i] * self.f[i])
            self.c[i, i], self.s[i, i] = c, 0.0
        for a, b in sorted({(min(int(x), int(y)), max(int(x), int(y))) for x, y in zip(net.f_bus, net.t_bus)}):
            r = float(net.vmax[a] * net.vmax[b])
            c = m.addVar(f"c{a}_{b}", lb=-r, ub=r)
            sv = m.addVar(f"s{a}_{b}", lb=-r, ub=r)
            m.addCons(c == self.e[a] * self.e[b] + self.f[a] * self.f[b])
            m.addCons(sv == self.f[a] * self.e[b] - self.e[a] * self.f[b])
            m.addCons(c * c + sv * sv <= self.c[a, a] * self.c[b, b])
            self.c[a, b], self.s[a, b] = c, sv
            self.c[b, a], self.s[b, a] = c, -1.0 * sv

    def _injection(self, row, i):
        """``(Re, Im)`` of ``V_i conj(row . V)`` for a sparse admittance row: linear in W,
        ``conj(y_ik) (c_ik + j s_ik)`` summed over the row."""
        p = q = 0.0
        for k, y in zip(row.indices, row.data):
            c, sv = self.c[i, int(k)], self.s[i, int(k)]
            p = p + y.real * c + y.imag * sv
            q = q + y.real * sv - y.imag * c
        return p, q

    def _balance(self, pd, qd) -> None:
        net, m = self.net, self.m
        yb, _, _ = net.ybus()
        yb = yb.tocsr()
        for i in range(net.n_bus):
            p, q = self._injection(yb.getrow(i), i)
            gens = np.flatnonzero(net.gen_bus == i)
            m.addCons(sum(self.pg[g] for g in gens) - pd[i] == p)
            m.addCons(sum(self.qg[g] for g in gens) - qd[i] == q)

    def _flows(self) -> list:
        net, m = self.net, self.m
        _, yf, yt = net.ybus()
        out = []
        for end, y, bus in (("f", yf.tocsr(), net.f_bus), ("t", yt.tocsr(), net.t_bus)):
            for k in np.flatnonzero(net.has_flow_limits):
                rate = float(net.rate_a[k])
                p = m.addVar(f"p{end}{k}", lb=-rate, ub=rate)
                q = m.addVar(f"q{end}{k}", lb=-rate, ub=rate)
                pe, qe = self._injection(y.getrow(k), int(bus[k]))
                m.addCons(p == pe)
                m.addCons(q == qe)
                m.addCons(p * p + q * q <= rate ** 2)
                out.append((end, int(k), p, q))
        return out

    def _angles(self) -> None:
        net, m = self.net, self.m
        half = np.pi / 2
        for k in np.flatnonzero(net.has_angle_limits):
            lo, hi = float(net.angmin[k]), float(net.angmax[k])
            if not (-half < lo and hi < half):
                self.relaxed.append(f"branch {k + 1} angle limits [{np.rad2deg(lo):g}, {np.rad2deg(hi):g}] deg")
                continue
            a, b = int(net.f_bus[k]), int(net.t_bus[k])
            wr, wi = self.c[a, b], self.s[a, b]
            m.addCons(wr >= 0)
            m.addCons(wi <= np.tan(hi) * wr)
            m.addCons(wi >= np.tan(lo) * wr)

    def _cost(self, lower: float | None):
        net, m = self.net, self.m
        c = np.zeros((net.n_gen, 3))
        c[:, : min(3, net.cost.shape[1])] = net.cost[:, :3]
        z = m.addVar("cost", lb=None if lower is None else float(lower), ub=None)
        m.addCons(z >= sum(c[g, 0] + c[g, 1] * self.pg[g] + c[g, 2] * self.pg[g] * self.pg[g]
                           for g in range(net.n_gen)))
        m.setObjective(z, "minimize")
        return z

    def give_start(self, res) -> bool:
        """Offer the polar solution ``res`` (vm, va, pg, qg) to SCIP as a feasible point."""
        net = self.net
        va = np.asarray(res.va) - float(res.va[int(net.ref[0])])
        e, f = np.asarray(res.vm) * np.cos(va), np.asarray(res.vm) * np.sin(va)
        v = e + 1j * f
        sol = self.m.createSol()
        for xs, vals in ((self.e, e), (self.f, f), (self.pg, res.pg), (self.qg, res.qg)):
            for x, val in zip(xs, vals):
                self.m.setSolVal(sol, x, float(val))
        for (a, b), c in self.c.items():
            if a <= b:
                w = v[a] * np.conj(v[b])
                self.m.setSolVal(sol, c, float(w.real))
                if a < b:
                    self.m.setSolVal(sol, self.s[a, b], float(w.imag))
        _, yf, yt = net.ybus()
        for end, k, p, q in self.flows:
            y, bus = (yf, net.f_bus) if end == "f" else (yt, net.t_bus)
            s = v[bus[k]] * np.conj(y.getrow(k) @ v)[0]
            self.m.setSolVal(sol, p, float(s.real))
            self.m.setSolVal(sol, q, float(s.imag))
        self.m.setSolVal(sol, self.z, float(net.total_cost(np.asarray(res.pg))))
        return bool(self.m.addSol(sol, free=True))


def global_bound(net, pd=None, qd=None, time_limit_s: float = 1800.0, start=None,
                 lower: float | None = None) -> GlobalResult:
    """Prove a lower bound on the ACOPF of ``net`` at load ``(pd, qd)`` (nominal where None) by
    SCIP's spatial branch-and-bound, within ``time_limit_s``; ``start``: a known solution (a
    :class:`~acopfbench.opf.acopf.SolveResult`) given as the first incumbent; ``lower``: a valid
    lower bound (a convex relaxation's) added as a cut on the cost."""
    pd, qd = net.check_loads(pd, qd)
    t0 = time.perf_counter()
    mdl = _Model(net, pd, qd, lower)
    if start is not None and getattr(start, "success", False):
        mdl.give_start(start)
    mdl.m.setParam("limits/time", float(time_limit_s))
    mdl.m.setParam("limits/gap", GLOBAL_GAP / 10)
    mdl.m.optimize()
    m = mdl.m
    lb, ub = float(m.getDualbound()), float(m.getPrimalbound())
    gap = (ub - lb) / abs(ub) if np.isfinite(ub) and np.isfinite(lb) and ub != 0 else float("inf")
    return GlobalResult(case=net.name, status=str(m.getStatus()), lower_bound=lb,
                        upper_bound=ub if np.isfinite(ub) else float("nan"), gap=max(gap, 0.0),
                        time_s=time.perf_counter() - t0, nodes=int(m.getNNodes()),
                        scip_version=f"SCIP {m.version()}", time_limit_s=float(time_limit_s),
                        relaxed=mdl.relaxed)
