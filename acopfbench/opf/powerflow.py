"""AC power flow by Newton-Raphson in polar form (MATPOWER's ``newtonpf``), for the recovery step
of the Baker (2020) baseline: given generator active powers ``pg`` and voltage set-points ``vg``
(predicted by a network), find the full state (vm, va) and the generation that closes the balance.

Bus types (:func:`bus_types`):

* slack: the reference buses ``net.ref``; angle fixed at ``net.va0[ref]``, vm at the set-point;
* PV: every other bus with at least one (in-service) generator; vm fixed at the set-point;
* PQ: the rest; vm and va free.

The set-point of a bus is the ``vg`` of its first generator.  Unlike MATPOWER's ``bustypes``, the
type column of the file is not consulted: a generator at a bus the file marks PQ still makes it PV.

With ``V = vm exp(j va)`` and the injections ``Sbus(V) = V conj(Ybus V)`` (p.u.), Newton solves

    F(x) = [ Re(Sbus(V) - S)[pv, pq] ; Im(Sbus(V) - S)[pq] ] = 0,   x = [va[pv, pq] ; vm[pq]]

with ``S = Cg pg - (pd + j qd)``, the Jacobian assembled from ``dSbus/dVa`` and ``dSbus/dVm``
(:func:`dsbus_dv`, MATPOWER's ``dSbus_dV``), until ``max |F| < tol`` (p.u.).  The state reached is
then completed (:meth:`PowerFlow.solve`) with the AC expressions the ACOPF uses
(:class:`~acopfbench.opf.formulation.ACModel`):

* the active power the slack bus needs, ``P_r(V) + pd_r``, goes to its first generator; others at
  that bus keep their given ``pg``;
* the reactive power each generator bus needs, ``Q_i(V) + qd_i``, is split among its generators in
  proportion to their ranges ``qmax - qmin`` as MATPOWER's ``pfsoln`` does: every generator of the
  bus at the same fraction of its range (:func:`split_reactive`), equally where any limit at the
  bus is infinite or all ranges are zero.

Reactive limits are not enforced (no PV -> PQ switching, MATPOWER's ``ENFORCE_Q_LIMS = 0``): a
generator beyond ``[qmin, qmax]`` is reported in :attr:`PowerFlowResult.violations` instead, as
are voltage-magnitude, slack active-power and branch-flow limits.  Angle-difference limits are not
checked.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from acopfbench.opf.formulation import ACModel, largest_violation, split_by_range
from acopfbench.grid.network import Network

#: ``max |F|`` (p.u.) beyond which the iteration is declared divergent and stopped.
DIVERGENCE_MISMATCH = 1e10


@dataclass
class PowerFlowResult:
    """One Newton power-flow solve; all powers in p.u. on ``net.base_mva``, angles in rad."""

    converged: bool
    iterations: int  # Newton steps taken
    vm: np.ndarray  # (n_bus,) p.u.
    va: np.ndarray  # (n_bus,) rad
    pg: np.ndarray  # (n_gen,) as given, except the slack generator(s): their solved output
    qg: np.ndarray  # (n_gen,) from the solution, split per bus by split_reactive
    slack_pg: float  # total active output of the generators at the slack bus(es)
    mismatch: float  # max |power-balance residual| over buses at the returned state
    violations: dict  # {"vm", "qg", "pg_slack", "flow"}: largest bound excess, p.u., >= 0
    max_violation: float  # max of violations.values()
    time_s: float  # wall time of PowerFlow.solve (checks, Newton, completion; not the Ybus build)

    def summary(self) -> dict:
        return {"converged": self.converged, "iterations": self.iterations, "mismatch": self.mismatch,
                "slack_pg": self.slack_pg, "max_violation": self.max_violation, "time_s": self.time_s,
                **{f"viol_{k}": v for k, v in self.violations.items()}}


# ------------------------------------------------------------------------------------------------
# Building blocks
# ------------------------------------------------------------------------------------------------

def bus_types(net: Network) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Internal indices (ref, pv, pq): ref = ``net.ref``; pv = other buses with a generator; pq = rest."""
    has_gen = np.zeros(net.n_bus, dtype=bool)
    has_gen[net.gen_bus] = True
    is_ref = np.zeros(net.n_bus, dtype=bool)
    is_ref[net.ref] = True
    return np.flatnonzero(is_ref), np.flatnonzero(has_gen & ~is_ref), np.flatnonzero(~has_gen & ~is_ref)


def dsbus_dv(ybus: sp.spmatrix, vm: np.ndarray, va: np.ndarray):
    """Sparse partial derivatives (dS/dVa, dS/dVm), each (n_bus x n_bus, complex), of the bus
    injections ``S = V conj(Ybus V)`` at ``V = vm exp(j va)`` (MATPOWER's ``dSbus_dV``, polar):

        dS/dVa = j diag(V) conj(diag(I) - Ybus diag(V)),
        dS/dVm = diag(V) conj(Ybus diag(exp(j va))) + conj(diag(I)) diag(exp(j va)),   I = Ybus V.
    """
    e = np.exp(1j * va)
    v = vm * e
    i = ybus @ v
    dv, di, de = sp.diags(v), sp.diags(i), sp.diags(e)
    ds_dva = 1j * dv @ (di - ybus @ dv).conj()
    ds_dvm = dv @ (ybus @ de).conj() + di.conj() @ de
    return sp.csr_matrix(ds_dva), sp.csr_matrix(ds_dvm)


def split_reactive(net: Network, q_bus: np.ndarray) -> np.ndarray:
    """Per-generator reactive output (n_gen,, p.u.) that sums, per bus, to ``q_bus`` (n_bus,, p.u.),
    by MATPOWER's ``pfsoln`` rule (:func:`acopfbench.opf.formulation.split_by_range`)."""
    return split_by_range(net.gen_bus, net.n_bus, net.qmin, net.qmax, q_bus)


def _vector(name: str, x, n: int, what: str, positive: bool = False) -> np.ndarray:
    """``x`` as a float array of shape (n,), or ValueError naming ``name``."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numeric, got {type(x).__name__}") from None
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},) (one entry per {what}), got shape {a.shape}")
    bad = ~np.isfinite(a)
    if np.any(bad):
        raise ValueError(f"{name} has NaN or inf entries at positions {np.flatnonzero(bad)[:5].tolist()}")
    if positive and np.any(a <= 0):
        raise ValueError(f"{name} must be > 0 (p.u. voltage magnitudes); entries "
                         f"{np.flatnonzero(a <= 0)[:5].tolist()} are not")
    return a.copy()


# ------------------------------------------------------------------------------------------------
# Solver
# ------------------------------------------------------------------------------------------------

class PowerFlow:
    """The power flow of one network: admittances, bus types and slack generators built once,
    :meth:`solve` per (pg, vg, loads)."""

    def __init__(self, net: Network):
        self.net = net.validate()
        self.model = ACModel(net)
        ybus, _, _ = net.ybus()
        self.ybus = sp.csr_matrix(ybus)
        self.ref, self.pv, self.pq = bus_types(net)
        self.pvpq = np.r_[self.pv, self.pq]
        self.cg = self.model.cg
        # first generator at each bus (-1 where none); slack generator = first at each ref bus
        first = np.full(net.n_bus, -1)
        for g in range(net.n_gen - 1, -1, -1):
            first[net.gen_bus[g]] = g
        self.first_gen = first
        missing = self.ref[first[self.ref] < 0]
        if missing.size:
            raise ValueError(f"{net.name}: reference bus {int(net.bus_ids[missing[0]])} has no in-service "
                             f"generator to act as slack")
        self.slack_gen = first[self.ref]
        self.at_ref = np.isin(net.gen_bus, self.ref)

    # --- Newton ------------------------------------------------------------------------------
    def _mismatch(self, vm, va, sbus) -> np.ndarray:
        v = vm * np.exp(1j * va)
        mis = v * np.conj(self.ybus @ v) - sbus
        return np.r_[mis.real[self.pvpq], mis.imag[self.pq]]

    def _jacobian(self, vm, va) -> sp.csc_matrix:
        """d F / d [va[pv, pq], vm[pq]] (square, sparse, real)."""
        ds_dva, ds_dvm = dsbus_dv(self.ybus, vm, va)
        pvpq, pq = self.pvpq, self.pq
        j11 = ds_dva[pvpq][:, pvpq].real
        j12 = ds_dvm[pvpq][:, pq].real
        j21 = ds_dva[pq][:, pvpq].imag
        j22 = ds_dvm[pq][:, pq].imag
        return sp.bmat([[j11, j12], [j21, j22]], format="csc")

    def newton(self, vm, va, sbus, tol: float, max_iter: int):
        """Newton iterations from (vm, va) on ``F = 0`` for bus injections ``sbus`` (p.u.).

        Returns (vm, va, converged, iterations, max|F|); stops at ``max |F| < tol``, after
        ``max_iter`` steps, at a singular Jacobian, or when a step gives a non-finite or divergent
        (> :data:`DIVERGENCE_MISMATCH`) mismatch, returning the last finite iterate.
        """
        vm, va = vm.copy(), va.copy()
        npvpq = len(self.pvpq)
        f = self._mismatch(vm, va, sbus)
        norm = float(np.max(np.abs(f))) if f.size else 0.0
        it = 0
        while norm >= tol and it < max_iter:
            try:
                dx = spla.splu(self._jacobian(vm, va)).solve(-f)
            except RuntimeError:  # exactly singular Jacobian
                break
            if not np.all(np.isfinite(dx)):
                break
            vm_new, va_new = vm.copy(), va.copy()
            va_new[self.pvpq] += dx[:npvpq]
            vm_new[self.pq] += dx[npvpq:]
            f_new = self._mismatch(vm_new, va_new, sbus)
            if not np.all(np.isfinite(f_new)):
                break
            it += 1
            vm, va, f = vm_new, va_new, f_new
            norm = float(np.max(np.abs(f)))
            if norm > DIVERGENCE_MISMATCH:
                break
        return vm, va, bool(norm < tol), it, norm

    # --- solve ----------------------------------------------------------------------------------
    def solve(self, pg, vg=None, pd=None, qd=None, va0=None, tol: float = 1e-8,
              max_iter: int = 30) -> PowerFlowResult:
        """Solve the power flow for generator outputs ``pg`` (n_gen,, p.u.), voltage set-points
        ``vg`` (n_gen,, p.u.; ``net.vg`` when None; the first generator's at a bus with several) and
        loads ``pd``, ``qd`` (n_bus,, p.u.; nominal when None), from a flat start (vm = set-point
        at PV and slack buses, 1 at PQ buses; va = the reference angle) or from angles ``va0``
        (n_bus,, rad; the slack angles stay at ``net.va0[ref]``).

        Non-convergence never raises: the result has ``converged=False`` and the state reached.
        Raises ValueError, naming the argument, for inputs of the wrong shape, NaN or inf.
        """
        t0 = time.perf_counter()
        net = self.net
        nb, ng = net.n_bus, net.n_gen
        pg = _vector("pg", pg, ng, "generator")
        vg = _vector("vg", net.vg if vg is None else vg, ng, "generator", positive=True)
        pd = _vector("pd", net.pd if pd is None else pd, nb, "bus")
        qd = _vector("qd", net.qd if qd is None else qd, nb, "bus")
        if va0 is not None:
            va0 = _vector("va0", va0, nb, "bus")
        if not tol > 0:
            raise ValueError(f"tol must be > 0, got {tol}")
        if int(max_iter) != max_iter or max_iter < 0:
            raise ValueError(f"max_iter must be a non-negative integer, got {max_iter}")

        gen_buses = np.flatnonzero(self.first_gen >= 0)
        vm = np.ones(nb)
        vm[gen_buses] = vg[self.first_gen[gen_buses]]
        va = np.full(nb, float(net.va0[self.ref[0]])) if va0 is None else va0.copy()
        va[self.ref] = net.va0[self.ref]

        sbus = self.cg @ pg - (pd + 1j * qd)
        vm, va, converged, it, _ = self.newton(vm, va, sbus, tol, int(max_iter))
        return self._result(vm, va, pg, pd, qd, converged, it, t0)

    def _result(self, vm, va, pg_in, pd, qd, converged, it, t0) -> PowerFlowResult:
        """Complete the state (vm, va) with the slack pg and all qg, and measure its violations."""
        net, m = self.net, self.model
        flows = m.branch_flows(vm, va)
        p, q = m.bus_injections(vm, va, flows)
        need_p, need_q = p + pd, q + qd
        pg = pg_in.copy()
        others = np.bincount(net.gen_bus, weights=np.where(self.at_ref, pg_in, 0.0), minlength=net.n_bus)
        pg[self.slack_gen] = need_p[self.ref] - (others[self.ref] - pg_in[self.slack_gen])
        qg = split_reactive(net, need_q)
        gp, gq = m.balance(vm, va, pg, qg, pd, qd, flows)
        mismatch = float(np.max(np.abs(np.r_[gp, gq])))  # NaN propagates

        def excess(x, lo, hi):
            with np.errstate(invalid="ignore"):
                return largest_violation(x - hi, lo - x)

        pf, qf, pt, qt = flows
        lim = net.has_flow_limits
        s = np.maximum(np.hypot(pf[lim], qf[lim]), np.hypot(pt[lim], qt[lim]))
        sg = self.slack_gen
        violations = {
            "vm": excess(vm, net.vmin, net.vmax),
            "qg": excess(qg, net.qmin, net.qmax),
            "pg_slack": excess(pg[sg], net.pmin[sg], net.pmax[sg]),
            "flow": largest_violation(s - net.rate_a[lim]),
        }
        return PowerFlowResult(
            converged=converged, iterations=it, vm=vm, va=va, pg=pg, qg=qg,
            slack_pg=float(np.sum(need_p[self.ref])), mismatch=mismatch, violations=violations,
            max_violation=largest_violation(list(violations.values())), time_s=time.perf_counter() - t0,
        )


def solve_power_flow(net: Network, pg, vg=None, pd=None, qd=None, va0=None, tol: float = 1e-8,
                     max_iter: int = 30) -> PowerFlowResult:
    """Newton AC power flow of ``net`` (see the module docstring and :meth:`PowerFlow.solve`).

    Builds a :class:`PowerFlow` per call; to solve one network many times, build it once.
    """
    return PowerFlow(net).solve(pg, vg=vg, pd=pd, qd=qd, va0=va0, tol=tol, max_iter=max_iter)
