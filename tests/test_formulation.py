"""The AC expressions of acopfbench/opf/formulation.py: the shape-safe selection `take` (CasADi turns a
1x1 vector indexed by a list into a row) and numpy/CasADi agreement of the branch flows on the
2-bus WB2, the network on which the row shapes crashed the builds."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from acopfbench.opf.formulation import ACModel, take
from acopfbench.grid.network import read_network

from tests.conftest import BUKHSH


@pytest.mark.parametrize("n, idx", [(1, []), (1, [0]), (1, [0, 0]), (3, []), (3, [2, 0]), (3, [1, 1, 1])])
def test_take_is_a_column(n, idx):
    v = ca.SX.sym("v", n)
    got = take(v, np.array(idx, dtype=int))
    assert got.shape == (len(idx), 1)
    vals = np.arange(1.0, n + 1)
    f = ca.Function("f", [v], [got])
    np.testing.assert_array_equal(np.asarray(f(vals)).ravel(), vals[idx])
    np.testing.assert_array_equal(take(vals, idx), vals[idx])


def test_wb2_symbolic_flows_equal_numeric():
    path = BUKHSH / "WB2.m"
    if not path.is_file():
        pytest.skip(f"{path} not available")
    net = read_network(path)
    m = ACModel(net)
    vm_s, va_s = ca.SX.sym("vm", net.n_bus), ca.SX.sym("va", net.n_bus)
    flows = ca.Function("fl", [vm_s, va_s], list(m.branch_flows(vm_s, va_s)))
    vm, va = np.array([0.97, 1.03]), np.array([0.0, -0.9])
    for got, want in zip(flows(vm, va), m.branch_flows(vm, va)):
        assert got.shape == (1, 1)
        np.testing.assert_allclose(np.asarray(got).ravel(), want, rtol=1e-12)


# ------------------------------------------------------------------------------------------------
# The constraint templates the ACOPF, the partial Lagrangian and the relaxation assemble from
# ------------------------------------------------------------------------------------------------

def _net39():
    from acopfbench.grid.cases import load_case
    return load_case("39")


def test_thermal_rows_and_bounds_are_squared_flows_and_rates():
    from acopfbench.opf.formulation import thermal_bounds, thermal_rows
    net = _net39()
    m = ACModel(net)
    rng = np.random.default_rng(3)
    vm, va = rng.uniform(0.95, 1.05, net.n_bus), rng.uniform(-0.3, 0.3, net.n_bus)
    pf, qf, pt, qt = m.branch_flows(vm, va)
    lim = np.flatnonzero(net.has_flow_limits)
    sf, st = thermal_rows(pf[lim], qf[lim], pt[lim], qt[lim])
    np.testing.assert_allclose(np.sqrt(sf), np.abs(pf[lim] + 1j * qf[lim]), rtol=1e-13)
    np.testing.assert_allclose(np.sqrt(st), np.abs(pt[lim] + 1j * qt[lim]), rtol=1e-13)
    lo, hi = thermal_bounds(net, lim)
    assert lo.shape == hi.shape == (2 * len(lim),) and np.all(lo == -np.inf)
    np.testing.assert_array_equal(np.sqrt(hi), np.r_[net.rate_a[lim], net.rate_a[lim]])


def test_angle_difference_limits_with_and_without_a_bound():
    from acopfbench.opf.formulation import angle_difference_limits, angle_difference_rows
    net = _net39()
    rows, lo, hi = angle_difference_limits(net)
    np.testing.assert_array_equal(rows, np.flatnonzero(net.has_angle_limits))
    np.testing.assert_array_equal(lo, net.angmin[rows])
    rows_b, lo_b, hi_b = angle_difference_limits(net, 0.5)
    np.testing.assert_array_equal(rows_b, np.arange(net.n_branch))
    assert np.all(lo_b >= -0.5) and np.all(hi_b <= 0.5) and np.all(lo_b >= net.angmin)
    va = np.linspace(-0.2, 0.2, net.n_bus)
    np.testing.assert_array_equal(angle_difference_rows(va, net, rows_b), va[net.f_bus] - va[net.t_bus])


def test_bound_free_angles_keeps_the_reference_fixed():
    from acopfbench.opf.formulation import bound_free_angles
    net = _net39()
    lbx, ubx = np.full(net.n_bus + 3, -np.inf), np.full(net.n_bus + 3, np.inf)
    lbx[net.ref] = ubx[net.ref] = 0.1
    bound_free_angles(net, lbx, ubx, slice(0, net.n_bus), None)
    assert np.sum(np.isfinite(lbx)) == len(net.ref)
    bound_free_angles(net, lbx, ubx, slice(0, net.n_bus), (-np.pi, np.pi))
    free = np.setdiff1d(np.arange(net.n_bus), net.ref)
    assert np.all(lbx[free] == -np.pi) and np.all(ubx[free] == np.pi)
    assert np.all(lbx[net.ref] == 0.1) and np.all(np.isinf(lbx[net.n_bus:]))


def test_cost_expression_equals_total_cost():
    from acopfbench.opf.formulation import cost_expression
    net = _net39()
    pg_s = ca.SX.sym("pg", net.n_gen)
    pg = np.random.default_rng(0).uniform(net.pmin, net.pmax)
    for constant in (None, float(np.sum(net.cost[:, 0]))):
        f = ca.Function("f", [pg_s], [cost_expression(net.cost, pg_s, constant)])
        assert float(f(pg)) == pytest.approx(net.total_cost(pg), rel=1e-12)
    assert float(ca.Function("f", [pg_s], [ACModel(net).cost(pg_s)])(pg)) == pytest.approx(net.total_cost(pg), rel=1e-12)


def test_to_dm_sums_duplicates():
    import scipy.sparse as sp

    from acopfbench.opf.formulation import to_dm
    m = sp.coo_matrix(([1.0, 2.0, 3.0, 4.0], ([0, 0, 2, 1], [1, 1, 0, 2])), shape=(3, 3))
    np.testing.assert_array_equal(np.asarray(ca.densify(to_dm(m))), m.toarray())
    assert to_dm(m).nnz() == 3


def test_largest_violation_never_hides_nan():
    from acopfbench.opf.formulation import largest_violation
    assert largest_violation() == 0.0
    assert largest_violation(np.array([-1.0, -2.0])) == 0.0
    assert largest_violation(np.array([-1.0]), [0.25]) == 0.25
    assert np.isnan(largest_violation(np.array([1.0, np.nan])))
