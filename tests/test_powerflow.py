"""Tests of acopfbench/opf/powerflow.py against two independent references: ACOPF solutions (CasADi +
IPOPT, a different code path to the same AC equations) and PYPOWER's ``runpf``."""

from __future__ import annotations

import dataclasses
import functools
import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.sparse as sp

from acopfbench.opf.acopf import ACOPF
from acopfbench.grid.network import read_network
from acopfbench.opf.powerflow import PowerFlow, bus_types, dsbus_dv, solve_power_flow, split_reactive

from tests.conftest import CASES_DIR as CASES
from tests.conftest import shared_case

BASE = CASES / "bukhsh" / "base_matpower"


@functools.lru_cache(maxsize=None)
def _net(path: str):
    return read_network(shared_case(Path(path).relative_to(CASES)))


@functools.lru_cache(maxsize=None)
def _opf(path: str):
    """(network, ACOPF solution at nominal loads); shared, never to be modified."""
    net = _net(path)
    r = ACOPF(net).solve()
    assert r.success, f"{path}: reference ACOPF failed ({r.status})"
    return net, r


def _per_bus(net, x):
    return np.bincount(net.gen_bus, weights=x, minlength=net.n_bus)


def _branch_s(net, vm, va):
    """|S_f|, |S_t| (p.u.) from Yf, Yt directly (not through ACModel)."""
    _, yf, yt = net.ybus()
    v = vm * np.exp(1j * va)
    return np.abs(v[net.f_bus] * np.conj(yf @ v)), np.abs(v[net.t_bus] * np.conj(yt @ v))


# ------------------------------------------------------------------------------------------------
# (1) the ACOPF solution is a power-flow solution
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("case", ["case9", "case39", "case118", "case24_ieee_rts"])
def test_reproduces_acopf_solution(case):
    """Given the ACOPF's pg and generator voltages, the power flow returns the ACOPF's state.
    case24_ieee_rts has several generators at the slack bus and at PV buses."""
    net, r = _opf(str(BASE / f"{case}.m"))
    pf = solve_power_flow(net, r.pg, vg=r.vm[net.gen_bus])
    assert pf.converged
    assert pf.mismatch < 1e-8
    assert 1 <= pf.iterations <= 8
    np.testing.assert_allclose(pf.vm, r.vm, rtol=0, atol=1e-6)
    np.testing.assert_allclose(pf.va, r.va, rtol=0, atol=1e-6)
    np.testing.assert_allclose(pf.pg, r.pg, rtol=0, atol=1e-6)
    np.testing.assert_allclose(_per_bus(net, pf.qg), _per_bus(net, r.qg), rtol=0, atol=1e-6)
    at_ref = np.isin(net.gen_bus, net.ref)
    assert pf.slack_pg == pytest.approx(r.pg[at_ref].sum(), abs=1e-6)
    # the ACOPF point satisfies every limit, and so does its power flow: in particular the
    # reactive split keeps each generator within its limits where the bus total is
    assert pf.max_violation < 1e-5, pf.violations
    # started from angles near the solution's (vm at PQ buses still 1), Newton reaches the same
    # point: the slack angle stays at the case's value whatever va0 says
    warm = solve_power_flow(net, r.pg, vg=r.vm[net.gen_bus], va0=r.va + 0.05)
    assert warm.converged and warm.iterations <= pf.iterations
    np.testing.assert_allclose(warm.vm, pf.vm, rtol=0, atol=1e-9)
    np.testing.assert_allclose(warm.va, pf.va, rtol=0, atol=1e-9)


# ------------------------------------------------------------------------------------------------
# (2) PYPOWER's runpf
# ------------------------------------------------------------------------------------------------

def _runpf(net):
    """PYPOWER's Newton power flow of the file-level case, Q limits not enforced."""
    from pypower.api import ppoption, runpf

    t = net.case.tables
    ppc = {"version": "2", "baseMVA": float(net.case.base_mva),
           "bus": t["bus"].copy(), "gen": t["gen"].copy(), "branch": t["branch"].copy()}
    opt = ppoption(VERBOSE=0, OUT_ALL=0, PF_ALG=1, PF_TOL=1e-11, PF_MAX_IT=30, ENFORCE_Q_LIMS=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res, ok = runpf(ppc, opt)
    assert ok, "PYPOWER runpf did not converge"
    return res


@pytest.mark.parametrize("path", [BASE / "case30.m", CASES / "pglib" / "pglib_opf_case118_ieee.m",
                                  BASE / "case24_ieee_rts.m"])
def test_matches_pypower(path):
    net = _net(str(path))
    # PYPOWER types buses by the file's type column; ours by generator presence: they must agree
    ref, pv, pq = bus_types(net)
    np.testing.assert_array_equal(net.bus_type[ref], 3)
    np.testing.assert_array_equal(net.bus_type[pv], 2)
    np.testing.assert_array_equal(net.bus_type[pq], 1)

    res = _runpf(net)
    base = net.case.base_mva
    rows = net.ext2int(res["bus"][:, 0])
    vm_ref = np.empty(net.n_bus)
    va_ref = np.empty(net.n_bus)
    vm_ref[rows], va_ref[rows] = res["bus"][:, 7], np.deg2rad(res["bus"][:, 8])
    pg_ref = res["gen"][net.gen_rows, 1] / base
    qg_ref = res["gen"][net.gen_rows, 2] / base

    pf = solve_power_flow(net, net.pg0, tol=1e-11)
    assert pf.converged and pf.mismatch < 1e-9
    np.testing.assert_allclose(pf.vm, vm_ref, rtol=0, atol=1e-6)
    # PYPOWER wraps angles into (-180, 180] degrees
    np.testing.assert_allclose(np.angle(np.exp(1j * (pf.va - va_ref))), 0.0, atol=1e-6)
    np.testing.assert_allclose(pf.pg, pg_ref, rtol=0, atol=1e-6)
    # per generator: the reactive split is MATPOWER's (case24 has several generators per bus)
    np.testing.assert_allclose(pf.qg, qg_ref, rtol=0, atol=1e-6)


# ------------------------------------------------------------------------------------------------
# (3) non-convergence
# ------------------------------------------------------------------------------------------------

def test_infeasible_loads_do_not_raise():
    net = _net(str(BASE / "case9.m"))
    pg = np.full(net.n_gen, 10 * net.pd.sum() / net.n_gen)
    pf = solve_power_flow(net, pg, pd=10 * net.pd, qd=10 * net.qd, max_iter=30)
    assert not pf.converged
    assert pf.iterations <= 30
    assert pf.mismatch > 1e-8
    assert np.all(np.isfinite(pf.vm)) and np.all(np.isfinite(pf.va))
    assert pf.vm.shape == (net.n_bus,) and pf.qg.shape == (net.n_gen,)


@pytest.mark.parametrize("bad_jacobian", [
    lambda n: sp.csc_matrix((n, n)),  # exactly singular
    lambda n: sp.csc_matrix(np.full((n, n), np.nan)),  # non-finite step
])
def test_failed_newton_step_returns_last_iterate(bad_jacobian):
    net = _net(str(BASE / "case9.m"))
    pfl = PowerFlow(net)
    start = pfl.solve(net.pg0, max_iter=0)
    pfl._jacobian = lambda vm, va: bad_jacobian(len(pfl.pvpq) + len(pfl.pq))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pf = pfl.solve(net.pg0)
    assert not pf.converged and pf.iterations == 0
    np.testing.assert_array_equal(pf.vm, start.vm)
    np.testing.assert_array_equal(pf.va, start.va)
    assert np.isfinite(pf.max_violation)


def test_max_iter_returns_state_reached():
    net = _net(str(BASE / "case118.m"))
    start = solve_power_flow(net, net.pg0, max_iter=0)
    assert not start.converged and start.iterations == 0
    gen_buses = np.unique(net.gen_bus)
    np.testing.assert_allclose(start.vm[gen_buses], net.vg[[np.flatnonzero(net.gen_bus == b)[0] for b in gen_buses]])
    np.testing.assert_allclose(np.delete(start.vm, gen_buses), 1.0)
    np.testing.assert_allclose(start.va, net.va0[net.ref[0]])
    one = solve_power_flow(net, net.pg0, max_iter=1)
    assert not one.converged and one.iterations == 1
    assert one.mismatch < start.mismatch
    full = solve_power_flow(net, net.pg0)
    assert full.converged and full.iterations <= 8


# ------------------------------------------------------------------------------------------------
# (4) violations
# ------------------------------------------------------------------------------------------------

def _tightened(kind, net, pf):
    """A copy of ``net`` with one limit tightened below the power-flow point, and the excess."""
    if kind == "vmax":
        b = int(np.argmax(pf.vm))
        vmax = net.vmax.copy()
        vmax[b] = pf.vm[b] - 0.01
        return dataclasses.replace(net, vmax=vmax), "vm", 0.01
    if kind == "vmin":
        b = int(np.argmin(pf.vm))
        vmin = net.vmin.copy()
        vmin[b] = pf.vm[b] + 0.02
        return dataclasses.replace(net, vmin=vmin), "vm", 0.02
    if kind == "qmax":
        g = int(np.flatnonzero(~np.isin(net.gen_bus, net.ref))[0])
        qmax = net.qmax.copy()
        qmax[g] = pf.qg[g] - 0.05
        qmin = np.minimum(net.qmin, qmax)
        return dataclasses.replace(net, qmax=qmax, qmin=qmin), "qg", 0.05
    if kind == "pmax_slack":
        g = int(np.flatnonzero(net.gen_bus == net.ref[0])[0])
        pmax = net.pmax.copy()
        pmax[g] = pf.pg[g] - 0.03
        return dataclasses.replace(net, pmax=pmax), "pg_slack", 0.03
    if kind in ("rate_a_from", "rate_a_to"):
        # the branch whose two ends differ most, limited between them: only one end exceeds
        sf, st = _branch_s(net, pf.vm, pf.va)
        hi, lo = (sf, st) if kind == "rate_a_from" else (st, sf)
        k = int(np.argmax(hi - lo))
        gap = hi[k] - lo[k]
        assert gap > 1e-3
        rate = net.rate_a.copy()
        rate[k] = hi[k] - gap / 2
        return dataclasses.replace(net, rate_a=rate), "flow", gap / 2
    raise KeyError(kind)


@pytest.mark.parametrize("kind", ["vmax", "vmin", "qmax", "pmax_slack", "rate_a_from", "rate_a_to"])
def test_violations_reported(kind):
    net, r = _opf(str(BASE / "case9.m"))
    base = solve_power_flow(net, r.pg, vg=r.vm[net.gen_bus])
    assert base.converged and base.max_violation < 1e-5
    tight, key, excess = _tightened(kind, net, base)
    pf = solve_power_flow(tight, r.pg, vg=r.vm[net.gen_bus])
    # limits are reported, not enforced: the state is unchanged (no PV -> PQ switching)
    assert pf.converged
    np.testing.assert_allclose(pf.vm, base.vm, atol=1e-12)
    np.testing.assert_allclose(pf.qg, base.qg, atol=1e-12)
    assert pf.violations[key] == pytest.approx(excess, abs=1e-9)
    assert set(pf.violations) == {"vm", "qg", "pg_slack", "flow"}
    assert all(v < 1e-5 for k, v in pf.violations.items() if k != key), pf.violations
    assert pf.max_violation == pytest.approx(excess, abs=1e-9)


def test_unlimited_branches_are_not_checked():
    net, r = _opf(str(BASE / "case9.m"))
    tight = dataclasses.replace(net, rate_a=np.full(net.n_branch, np.inf))
    pf = solve_power_flow(tight, r.pg, vg=r.vm[net.gen_bus])
    assert pf.violations["flow"] == 0.0


# ------------------------------------------------------------------------------------------------
# (5) input validation
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name, make", [
    ("pg", lambda n: {"pg": n.pg0[:-1]}),
    ("pg", lambda n: {"pg": np.r_[np.nan, n.pg0[1:]]}),
    ("pg", lambda n: {"pg": n.pg0[:, None]}),
    ("vg", lambda n: {"vg": np.r_[n.vg, 1.0]}),
    ("vg", lambda n: {"vg": np.r_[n.vg[:-1], np.nan]}),
    ("vg", lambda n: {"vg": np.r_[n.vg[:-1], 0.0]}),
    ("pd", lambda n: {"pd": n.pd[:3]}),
    ("qd", lambda n: {"qd": np.r_[n.qd[:-1], np.inf]}),
    ("va0", lambda n: {"va0": np.zeros(n.n_bus + 1)}),
])
def test_bad_input_raises_naming_argument(name, make):
    net = _net(str(BASE / "case9.m"))
    kwargs = {"pg": net.pg0}
    kwargs.update(make(net))
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        solve_power_flow(net, **kwargs)


# ------------------------------------------------------------------------------------------------
# building blocks
# ------------------------------------------------------------------------------------------------

def test_dsbus_dv_matches_finite_differences():
    net = _net(str(BASE / "case9.m"))
    ybus, _, _ = net.ybus()
    rng = np.random.default_rng(0)
    vm = 1 + 0.05 * rng.standard_normal(net.n_bus)
    va = 0.2 * rng.standard_normal(net.n_bus)

    def s(vm, va):
        v = vm * np.exp(1j * va)
        return v * np.conj(ybus @ v)

    d_va, d_vm = dsbus_dv(ybus, vm, va)
    h = 1e-7
    eye = np.eye(net.n_bus)
    fd_va = np.column_stack([(s(vm, va + h * e) - s(vm, va - h * e)) / (2 * h) for e in eye])
    fd_vm = np.column_stack([(s(vm + h * e, va) - s(vm - h * e, va)) / (2 * h) for e in eye])
    np.testing.assert_allclose(d_va.toarray(), fd_va, atol=1e-6)
    np.testing.assert_allclose(d_vm.toarray(), fd_vm, atol=1e-6)


def test_split_reactive_rule():
    toy = SimpleNamespace(
        n_bus=4, gen_bus=np.array([0, 0, 1, 1, 2, 2, 3]),
        qmin=np.array([0.0, 0.0, -1.0, 0.0, 0.1, 0.3, -np.inf]),
        qmax=np.array([1.0, 3.0, 1.0, 1.0, 0.1, 0.3, np.inf]),
    )
    q_bus = np.array([2.0, 0.5, 0.6, 0.7])
    qg = split_reactive(toy, q_bus)
    # bus 0: proportional to ranges 1:3; bus 1: both at the same fraction (1/2) of their range;
    # bus 2: zero ranges, the excess over sum(qmin) = 0.2 shared equally; bus 3: infinite, all of it
    np.testing.assert_allclose(qg, [0.5, 1.5, 0.0, 0.5, 0.2, 0.4, 0.7], atol=1e-14)
    np.testing.assert_allclose(np.bincount(toy.gen_bus, qg), q_bus, atol=1e-14)


def test_several_generators_per_bus():
    """Extra generators at the slack bus and a PV bus: the state is that of the combined output;
    the slack's first generator absorbs the balance, the others keep their pg; the first
    generator's set-point is used; Q is split at equal fractions of the ranges."""
    net, r = _opf(str(BASE / "case9.m"))
    base = solve_power_flow(net, r.pg, vg=r.vm[net.gen_bus])
    slack = int(np.flatnonzero(net.gen_bus == net.ref[0])[0])
    pv = int(np.flatnonzero(~np.isin(net.gen_bus, net.ref))[0])
    extra = np.array([slack, pv])
    cat = lambda a, new: np.r_[a, new]  # noqa: E731
    big = dataclasses.replace(
        net, gen_bus=cat(net.gen_bus, net.gen_bus[extra]), gen_rows=cat(net.gen_rows, [-1, -1]),
        pmin=cat(net.pmin, [0.0, 0.0]), pmax=cat(net.pmax, [1.0, 1.0]),
        qmin=cat(net.qmin, [-0.2, 0.0]), qmax=cat(net.qmax, [0.4, 0.5]),
        vg=cat(net.vg, [1.5, 0.5]), pg0=cat(net.pg0, [0.0, 0.0]), qg0=cat(net.qg0, [0.0, 0.0]),
        cost=np.vstack([net.cost, net.cost[extra]]))
    pg = np.r_[r.pg, 0.3, 0.2]
    pg[pv] -= 0.2
    vg = np.r_[r.vm[net.gen_bus], 1.5, 0.5]  # the extra set-points must be ignored
    pf = PowerFlow(big).solve(pg, vg=vg)
    assert pf.converged
    np.testing.assert_allclose(pf.vm, base.vm, atol=1e-9)
    np.testing.assert_allclose(pf.va, base.va, atol=1e-9)
    assert pf.slack_pg == pytest.approx(base.slack_pg, abs=1e-9)
    assert pf.pg[-2] == 0.3 and pf.pg[-1] == 0.2
    assert pf.pg[slack] == pytest.approx(base.pg[slack] - 0.3, abs=1e-9)
    np.testing.assert_allclose(_per_bus(big, pf.qg), _per_bus(net, base.qg), atol=1e-9)
    for g_first, g_extra in ((slack, -2), (pv, -1)):
        frac = (pf.qg[[g_first, g_extra]] - big.qmin[[g_first, g_extra]]) / (
            big.qmax[[g_first, g_extra]] - big.qmin[[g_first, g_extra]])
        assert frac[0] == pytest.approx(frac[1], abs=1e-9)


def test_reference_bus_without_generator_is_refused():
    net = _net(str(BASE / "case9.m"))
    keep = net.gen_bus != net.ref[0]
    bare = dataclasses.replace(
        net, gen_bus=net.gen_bus[keep], gen_rows=net.gen_rows[keep], pmin=net.pmin[keep],
        pmax=net.pmax[keep], qmin=net.qmin[keep], qmax=net.qmax[keep], vg=net.vg[keep],
        pg0=net.pg0[keep], qg0=net.qg0[keep], cost=net.cost[keep])
    with pytest.raises(ValueError, match="reference bus"):
        PowerFlow(bare)


def test_nan_network_reports_nan_violations(monkeypatch):
    """With a NaN admittance (past Network.validate, which refuses it) the mismatch and the
    violations are NaN, never 0.0, and the power flow is not converged."""
    from acopfbench.grid.network import Network

    net = _net(str(BASE / "case9.m"))
    monkeypatch.setattr(Network, "validate", lambda self: self)
    r = net.r.copy()
    r[2] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pf = PowerFlow(dataclasses.replace(net, r=r)).solve(net.pg0)
    assert not pf.converged
    assert np.isnan(pf.mismatch) and np.isnan(pf.max_violation) and np.isnan(pf.violations["flow"])
