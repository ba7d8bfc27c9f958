"""The named starts of :mod:`acopfbench.opf.start`; here IPOPT's own default start (``default``: every
variable at the middle of its bounds, 0 where a side is unbounded) on the bundled networks."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from acopfbench.opf.acopf import ACOPF
from acopfbench.opf.start import START_KINDS, default_start, flat_start, make_start
from acopfbench.grid.network import read_network

from tests.test_solve import run_cli

CASES = Path(__file__).resolve().parents[1] / "acopfbench" / "grid" / "cases"
CASE22_GLOBAL = 4538.80093  # certified global optimum of case22loop, $/h (KNOWN_OPTIMA.md)


@pytest.fixture(scope="module")
def acopf22() -> ACOPF:
    return ACOPF(read_network(CASES / "case22loop.m"))


@pytest.mark.parametrize("case", ["case22loop", "case39", "case118mod"])
def test_default_start_entries(case):
    m = ACOPF(read_network(CASES / f"{case}.m"))
    net = m.net
    st = default_start(m)
    assert st.kind == "default" and st.lam_x0 is None and st.options == {}
    assert np.all(np.isfinite(st.x0)) and st.x0.shape == (m.nx,)
    va, vm, pg, qg = m.unpack(st.x0)
    free = np.setdiff1d(np.arange(net.n_bus), net.ref)
    np.testing.assert_array_equal(va[free], 0.0)  # unbounded angles: 0
    np.testing.assert_allclose(va[net.ref], net.va0[net.ref], rtol=0, atol=0)  # fixed: their value
    np.testing.assert_allclose(vm, 0.5 * (net.vmin + net.vmax), rtol=0, atol=1e-15)
    fin = np.isfinite(net.pmin) & np.isfinite(net.pmax)
    np.testing.assert_allclose(pg[fin], 0.5 * (net.pmin + net.pmax)[fin], rtol=0, atol=1e-15)
    finq = np.isfinite(net.qmin) & np.isfinite(net.qmax)
    np.testing.assert_allclose(qg[finq], 0.5 * (net.qmin + net.qmax)[finq], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(make_start(m, "default").x0, st.x0)


def test_default_start_case39_numbers():
    """Pinned entries on case39: vm bounds [0.94, 1.06] -> 1.0; generator 1 (bus 30) Pg in
    [0, 10.4] p.u. -> 5.2, Qg in [1.4, 4.0] p.u. -> 2.7."""
    m = ACOPF(read_network(CASES / "case39.m"))
    va, vm, pg, qg = m.unpack(default_start(m).x0)
    np.testing.assert_allclose(vm, 1.0, rtol=0, atol=1e-12)
    assert abs(pg[0] - 5.2) < 1e-12 and abs(qg[0] - 2.7) < 1e-12


def test_default_start_unbounded_and_one_sided_sides():
    """0 where both sides are unbounded, 0 clipped into a one-sided bound, a fixed variable at its
    value; never NaN, even with infinite bounds."""

    class _NLP:
        lbx = np.array([-np.inf, -np.inf, 2.0, -np.inf, 3.0, -1.0, -np.inf])
        ubx = np.array([np.inf, 5.0, np.inf, -4.0, 3.0, 2.0, 0.5])

    st = default_start(_NLP())
    np.testing.assert_array_equal(st.x0, [0.0, 0.0, 2.0, -4.0, 3.0, 0.5, 0.0])
    assert not np.any(np.isnan(st.x0))


def test_default_start_with_angle_bounds():
    m = ACOPF(read_network(CASES / "case22loop.m"), va_bounds=(-1.0, 0.5))
    va = m.unpack(default_start(m).x0)[0]
    free = np.setdiff1d(np.arange(m.net.n_bus), m.net.ref)
    np.testing.assert_allclose(va[free], -0.25, rtol=0, atol=1e-15)


def test_default_start_solves_case22_to_global(acopf22):
    r = acopf22.solve(start="default")
    assert r.success and r.start == "default"
    assert abs(r.objective - CASE22_GLOBAL) / CASE22_GLOBAL <= 1e-6


def test_default_generation_as_flat_on_case22(acopf22):
    """Against flat on case22loop: the same pg and qg (both at the
    middle of finite bounds)."""
    m = acopf22
    d, f = m.unpack(default_start(m).x0), m.unpack(flat_start(m).x0)
    for a, b in zip(d[2:], f[2:]):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-15)


def test_start_kinds_named():
    assert START_KINDS == ("flat", "default", "random", "case")


def test_cli_default_start():
    p = run_cli("acopfbench.solve", "case22loop", "--start", "default", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["start"] == "default" and out["success"] is True
    assert abs(out["objective"] - CASE22_GLOBAL) / CASE22_GLOBAL <= 1e-6
