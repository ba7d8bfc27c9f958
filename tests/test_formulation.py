"""The AC expressions of acopfbench/formulation.py: the shape-safe selection `take` (CasADi turns a
1x1 vector indexed by a list into a row) and numpy/CasADi agreement of the branch flows on the
2-bus WB2, the network on which the row shapes crashed the builds."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from acopfbench.formulation import ACModel, take
from acopfbench.network import read_network

from .conftest import BUKHSH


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
