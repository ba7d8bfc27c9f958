"""Tests of acopfbench/certify/relaxation.py: the SOC relaxation against published gaps and certified optima.

References: PGLib-OPF v23.07 BASELINE table (AC objective and SOC gap of PowerModels'
SOCWRPowerModel), and the certified global optima of Bukhsh et al.'s networks
(``$ACOPFBENCH_CASES/bukhsh/KNOWN_OPTIMA.md``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from acopfbench.opf.acopf import ACOPF
from acopfbench.grid.cases import load_case
from acopfbench.opf.formulation import ACModel
from acopfbench.grid.network import read_network
from acopfbench.certify.relaxation import SOCRelaxation, optimality_gap
from acopfbench.certify.wspace import RelaxationError

from tests.conftest import CASES_DIR as SHARED
from tests.conftest import PGLIB_BASELINE, shared_network as _shared



@pytest.mark.parametrize("case", sorted(PGLIB_BASELINE))
def test_pglib_soc_gap_matches_published(case):
    net = _shared(f"pglib/{case}.m")
    f_pub, gap_pub = PGLIB_BASELINE[case]
    ac = ACOPF(net).solve()
    assert ac.success
    assert abs(ac.objective - f_pub) / f_pub < 1e-4  # the AC optimum PGLib reports (5 digits)
    rel = SOCRelaxation(net).solve()
    assert rel.success, rel.status
    assert rel.lower_bound <= ac.objective
    assert abs(100 * optimality_gap(ac.objective, rel.lower_bound) - gap_pub) <= 0.05


def test_case22loop_gap_is_near_zero():
    net = load_case("22")
    ac = ACOPF(net).solve()
    assert ac.success and abs(ac.objective - 4538.80093) < 1e-3  # certified global optimum
    rel = SOCRelaxation(net).solve()
    assert rel.success
    gap = optimality_gap(ac.objective, rel.lower_bound)
    assert -1e-8 <= gap < 1e-4


@pytest.mark.parametrize("name, f_global", [("case9", 5296.69), ("39", 41864.1774), ("118", 129625.026)])
def test_lower_bound_below_ac_objective(name, f_global):
    net = _shared("bukhsh/base_matpower/case9.m") if name == "case9" else load_case(name)
    ac = ACOPF(net).solve()
    assert ac.success and abs(ac.objective - f_global) / f_global < 1e-5
    rel = SOCRelaxation(net).solve()
    assert rel.success
    assert rel.lower_bound <= ac.objective
    assert 0 <= optimality_gap(ac.objective, rel.lower_bound) < 0.01


def test_sampled_load_with_built_once_object():
    net = load_case("118")
    rel = SOCRelaxation(net)
    solver = rel.solver
    nominal = rel.solve()
    pd, qd = 1.01 * net.pd, 1.01 * net.qd
    sampled = rel.solve(pd, qd)
    assert rel.solver is solver
    assert nominal.success and sampled.success
    assert sampled.lower_bound > nominal.lower_bound  # 1 % more load costs more
    ac = ACOPF(net).solve(pd, qd)
    assert ac.success and sampled.lower_bound <= ac.objective
    again = rel.solve()
    assert again.lower_bound == pytest.approx(nominal.lower_bound, rel=1e-9)
    assert sampled.solve_time_s > 0 and sampled.iterations > 0


def _with_reversed_parallel_branch(net):
    """case with a phase shifter, an off-nominal tap and a branch parallel to branch 0 but
    reversed, so that every term of the W-space flows is exercised."""
    net = dataclasses.replace(net)
    net.tap = net.tap.copy()
    net.shift = net.shift.copy()
    net.tap[1], net.shift[1] = 1.04, np.deg2rad(5.0)
    arrays = {}
    for name in ("r", "x", "b", "rate_a", "angmin", "angmax", "branch_rows"):
        a = getattr(net, name)
        arrays[name] = np.r_[a, a[0]]
    arrays["f_bus"] = np.r_[net.f_bus, net.t_bus[0]]
    arrays["t_bus"] = np.r_[net.t_bus, net.f_bus[0]]
    arrays["tap"] = np.r_[net.tap, 0.97]
    arrays["shift"] = np.r_[net.shift, np.deg2rad(-3.0)]
    return dataclasses.replace(net, **arrays)


def test_w_space_flows_equal_polar_flows():
    net = _with_reversed_parallel_branch(load_case("39"))
    rel = SOCRelaxation(net)
    assert rel.n_pair == net.n_branch - 1 and rel.branch_sign[-1] == -1
    rng = np.random.default_rng(1)
    vm = rng.uniform(0.9, 1.1, net.n_bus)
    va = rng.uniform(-0.5, 0.5, net.n_bus)
    x = rel.lift(vm, va, net.pg0, net.qg0)
    for got, want in zip(rel.branch_flows(x), ACModel(net).branch_flows(vm, va)):
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)


def test_ac_solution_is_feasible_for_the_relaxation():
    # the lifted AC optimum satisfies every constraint of the relaxation, LNCs and angle cuts
    # included (case30 has +-30 degree limits on every branch and off-nominal taps)
    net = _shared("pglib/pglib_opf_case30_ieee.m")
    ac = ACOPF(net).solve()
    rel = SOCRelaxation(net)
    assert len(rel.ang) == rel.n_pair and len(rel.lnc) == rel.n_pair
    x = rel.lift(ac.vm, ac.va, ac.pg, ac.qg)
    assert rel.violation(x, net.pd, net.qd) < 1e-6
    # limits wider than +-90 degrees (half-planes only), one-sided (nothing) and wider than 180
    # degrees (nothing) still admit the AC point
    angmin, angmax = net.angmin.copy(), net.angmax.copy()
    angmin[:3], angmax[:3] = np.deg2rad([-100.0, -np.inf, -150.0]), np.deg2rad([60.0, 30.0, 150.0])
    wide = SOCRelaxation(dataclasses.replace(net, angmin=angmin, angmax=angmax))
    assert {0, 1, 2}.isdisjoint(wide.lnc) and 0 in wide.ang and {1, 2}.isdisjoint(wide.ang)
    assert wide.lbx[wide.i_wr][0] < 0  # no PowerModels bound beyond +-90 degrees
    assert wide.violation(x, net.pd, net.qd) < 1e-6
    assert wide.solve().lower_bound <= rel.solve().lower_bound + 1e-6


def test_failed_solve_gives_nan():
    net = load_case("22")
    rel = SOCRelaxation(net)
    infeasible = rel.solve(50 * net.pd, 50 * net.qd)
    assert not infeasible.success and np.isnan(infeasible.lower_bound)
    capped = SOCRelaxation(net, {"max_iter": 2}).solve()
    assert capped.status == "Maximum_Iterations_Exceeded"
    assert not capped.success and np.isnan(capped.lower_bound)
    assert capped.options["max_iter"] == 2


def test_nonconvex_cost_is_refused():
    net = load_case("22")
    concave = dataclasses.replace(net, cost=np.c_[net.cost[:, :2], -np.ones(net.n_gen)])
    with pytest.raises(RelaxationError, match="negative quadratic"):
        SOCRelaxation(concave)
    cubic = dataclasses.replace(net, cost=np.c_[net.cost, np.ones(net.n_gen)])
    with pytest.raises(RelaxationError, match="degree 3"):
        SOCRelaxation(cubic)


def test_optimality_gap():
    assert optimality_gap(200.0, 150.0) == pytest.approx(0.25)
    assert np.isnan(optimality_gap(200.0, float("nan")))


# ------------------------------------------------------------------------------------------------
# One bus pair (the 2-bus WB2): CasADi indexes a 1x1 vector by a list as a row, which crashed the
# build ("Dimension mismatch for (x*y), x is 0x1, while y is 1x0") and with it the dataset build
# ------------------------------------------------------------------------------------------------

WB2_GLOBAL = 877.7777778  # Bukhsh et al.'s WB2 archive optimum ($/h)


def _wb2(tmp_path, extra: str = ""):
    src = SHARED / "bukhsh" / "WB2.m"
    if not src.is_file():
        pytest.skip(f"{src} not available")
    p = tmp_path / "WB2x.m"
    p.write_text(src.read_text() + "\n" + extra)
    return read_network(p)


@pytest.mark.parametrize("extra", ["", "mpc.branch(1,6) = 0;\n", "mpc.branch(1,12) = -80;\nmpc.branch(1,13) = 80;\n"],
                         ids=["as-is", "no-flow-limit", "angle-limits"])
def test_single_pair_network_bound_is_exact(tmp_path, extra):
    net = _wb2(tmp_path, extra)
    assert net.n_branch == 1 and net.n_gen == 1
    rel = SOCRelaxation(net)
    assert rel.n_pair == 1 and len(rel.ang) == (1 if "12" in extra else 0)
    res = rel.solve()
    assert res.success, res.status
    # on one line the relaxation is exact at this load: its bound is the global optimum
    assert res.lower_bound == pytest.approx(WB2_GLOBAL, rel=1e-6)
    sampled = rel.solve(1.002 * net.pd, 1.002 * net.qd)  # the dataset build's kind of call
    assert sampled.success and sampled.lower_bound > res.lower_bound


def test_nan_point_reports_nan(monkeypatch):
    net = load_case("22")
    rel = SOCRelaxation(net)
    x = rel.start(net.pd)
    assert np.isfinite(rel.violation(x, net.pd, net.qd))
    x[rel.i_wr.start] = np.nan
    assert np.isnan(rel.violation(x, net.pd, net.qd))  # it was max(0.0, finite entries only)
    from acopfbench.grid.network import Network

    monkeypatch.setattr(Network, "validate", lambda self: self)
    r = net.r.copy()
    r[0] = np.nan
    with np.errstate(invalid="ignore"):
        res = SOCRelaxation(dataclasses.replace(net, r=r)).solve()
    assert res.status == "Invalid_Number_Detected" and not res.success
    assert np.isnan(res.lower_bound) and np.isnan(res.max_violation)
