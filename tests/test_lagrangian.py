"""The partial Lagrangian of eq. (2): its stationarity residual vanishes at an ACOPF solution with
that solution's own multipliers (the ACOPF and the Lagrangian are two different CasADi NLPs, so
this checks the dualised rows, their sign convention and the order of the kept rows), its
minimiser is a deterministic map, and on the 22-bus ring the minimiser at the local solution's
multipliers is a start from which IPOPT reaches the global optimum (the paper's small-case claim)."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from acopfbench.opf.acopf import ACOPF
from acopfbench.opf.start import primal_start
from acopfbench.grid.cases import load_case
from acopfbench.opf.lagrangian import VARIANTS, PartialLagrangian, make_lagrangian

# Certified / archived optima (KNOWN_OPTIMA.md, as in test_acopf.py), $/h.
CASE22_GLOBAL, CASE22_LOOPFLOW = 4538.80093, 5929.14142
CASE39_OPT, CASE118MOD_GLOBAL = 41864.1774, 129625.026

STAT_RTOL = 1e-5  # |stationarity|_inf relative to the cost gradient's scale


@functools.lru_cache(maxsize=None)
def _net(name):
    return load_case(name)


@functools.lru_cache(maxsize=None)
def _acopf(name) -> ACOPF:
    return ACOPF(_net(name))


@functools.lru_cache(maxsize=None)
def _lagrangian(name) -> PartialLagrangian:
    return PartialLagrangian(_net(name))


@functools.lru_cache(maxsize=None)
def _solution(name, start):
    return _acopf(name).solve(start=start)


def _tight39():
    """case39 with the most loaded line's rate_a at 90 % of its flow at the optimum and an angle
    limit at 80 % of the largest angle difference: at the optimum of this network a flow limit and
    an angle limit are active, so mu_sf / mu_st / mu_ang are nonzero (none of the bundled cases has
    an active flow or angle limit at nominal load)."""
    net = _net("39")
    r = _solution("39", "flat")
    v = r.vm * np.exp(1j * r.va)
    _, yf, yt = net.ybus()
    s = np.maximum(np.abs(v[net.f_bus] * np.conj(yf @ v)), np.abs(v[net.t_bus] * np.conj(yt @ v)))
    k = int(np.argmax(s / net.rate_a))
    d = r.va[net.f_bus] - r.va[net.t_bus]
    j = int(np.argmax(np.abs(d)))
    rate, amin, amax = net.rate_a.copy(), net.angmin.copy(), net.angmax.copy()
    rate[k] = 0.9 * s[k]
    if d[j] > 0:
        amax[j] = 0.8 * d[j]
    else:
        amin[j] = 0.8 * d[j]
    return dataclasses.replace(net, name="case39tight", rate_a=rate, angmin=amin, angmax=amax)


def _cost_gradient_scale(net, pg) -> float:
    """max |dc_g/dpg_g| at pg ($/h per p.u.), from the cost coefficients (numpy, not CasADi)."""
    c = net.cost
    powers = np.arange(1, c.shape[1])
    grad = np.sum(c[:, 1:] * powers * pg[:, None] ** (powers - 1), axis=1)
    return float(np.max(np.abs(grad)))


def _residual(lag, r, lam_p=None, lam_q=None, lam_h=None, lam_x=None) -> float:
    lam_p = r.lam_p if lam_p is None else lam_p
    lam_q = r.lam_q if lam_q is None else lam_q
    lam_h = np.r_[r.mu_sf, r.mu_st, r.mu_ang] if lam_h is None else lam_h
    lam_x = r.lam_x if lam_x is None else lam_x
    s = lag.stationarity(r.x, r.pd, r.qd, lam_p, lam_q, lam_h, lam_x)
    return float(np.max(np.abs(s))) / _cost_gradient_scale(lag.net, r.pg)


CASES = [("22", "flat", CASE22_GLOBAL), ("22", "case", CASE22_LOOPFLOW), ("39", "flat", CASE39_OPT),
         ("118", "flat", CASE118MOD_GLOBAL)]


@pytest.mark.parametrize("name, start, objective", CASES, ids=[f"{c}-{s}" for c, s, _ in CASES])
def test_stationarity_at_acopf_multipliers(name, start, objective):
    """grad L_mu + J_h' lam_h + lam_x = 0 at an ACOPF KKT point, mu = its (lam_p, lam_q): the
    partial Lagrangian's gradient is the ACOPF's KKT residual.  Flipping the sign of mu (or of the
    bound multipliers) leaves a residual of the order of the cost gradient itself."""
    r = _solution(name, start)
    assert r.success
    assert r.objective == pytest.approx(objective, rel=1e-6)
    lag = _lagrangian(name)
    assert _residual(lag, r) < STAT_RTOL
    assert _residual(lag, r, lam_p=-r.lam_p, lam_q=-r.lam_q) > 0.1
    assert _residual(lag, r, lam_p=-r.lam_p) > 0.1
    assert _residual(lag, r, lam_x=-r.lam_x) > 1e-2


def test_stationarity_with_active_flow_and_angle_limits():
    """On a network where a thermal and an angle limit bind, the kept rows' multipliers enter with
    the ACOPF's sign and in its order (from-end flows, to-end flows, angle rows)."""
    net = _tight39()
    r = ACOPF(net).solve()
    assert r.success
    assert np.max(np.abs(np.r_[r.mu_sf, r.mu_st])) > 1.0 and np.max(np.abs(r.mu_ang)) > 1.0
    lag = PartialLagrangian(net)
    assert _residual(lag, r) < STAT_RTOL
    assert _residual(lag, r, lam_h=-np.r_[r.mu_sf, r.mu_st, r.mu_ang]) > 0.1
    assert _residual(lag, r, lam_h=np.r_[r.mu_st, r.mu_sf, r.mu_ang]) > 0.1  # from/to swapped
    assert _residual(lag, r, lam_h=np.r_[r.mu_sf, r.mu_st, 0 * r.mu_ang]) > 0.1  # angle row dropped


def test_minimiser_is_deterministic():
    """(load, mu) -> minimiser is a map: the same solve twice, and on a freshly built
    Lagrangian, returns bit-identical arrays from the one fixed start."""
    r = _solution("22", "case")
    a = _lagrangian("22").solve(r.lam_p, r.lam_q, r.pd, r.qd)
    b = _lagrangian("22").solve(r.lam_p, r.lam_q, r.pd, r.qd)
    c = PartialLagrangian(_net("22")).solve(r.lam_p, r.lam_q, r.pd, r.qd)
    assert a.success and a.start == "flat"
    for other in (b, c):
        for f in ("vm", "va", "pg", "qg"):
            np.testing.assert_array_equal(getattr(a, f), getattr(other, f))
        assert other.value == a.value and other.iterations == a.iterations


def test_minimiser_at_global_multipliers_has_zero_duality_gap():
    """At the global solution's multipliers L_mu's minimum equals the optimum (the 22-bus ring's SOC
    relaxation is tight, so the Lagrangian dual, at least as strong, has no gap) and the minimiser
    found from the flat start attains it."""
    r = _solution("22", "flat")
    lr = _lagrangian("22").solve(r.lam_p, r.lam_q, r.pd, r.qd)
    assert lr.success
    assert lr.value == pytest.approx(CASE22_GLOBAL, rel=1e-6)


def test_local_multipliers_lead_to_global_on_22_ring():
    """The paper's claim on the 22-bus network: the Lagrangian minimiser at the *local* (loop-flow)
    solution's multipliers, used as a primal start, takes IPOPT to the global optimum, whereas the
    local solution's own voltages (same start construction) stay on the local branch."""
    nlp = _acopf("22")
    loc = _solution("22", "case")
    assert loc.objective == pytest.approx(CASE22_LOOPFLOW, rel=1e-6)
    lr = _lagrangian("22").solve(loc.lam_p, loc.lam_q, loc.pd, loc.qd)
    assert lr.success
    assert lr.value < CASE22_GLOBAL  # weak duality: a dual bound below the global optimum
    res = nlp.solve(loc.pd, loc.qd, start=primal_start(nlp, lr.vm, lr.va, pd=loc.pd, qd=loc.qd))
    assert res.success
    assert res.objective == pytest.approx(CASE22_GLOBAL, rel=1e-6)
    control = nlp.solve(loc.pd, loc.qd, start=primal_start(nlp, loc.vm, loc.va, pd=loc.pd, qd=loc.qd))
    assert control.objective == pytest.approx(CASE22_LOOPFLOW, rel=1e-6)


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_variants_build_and_solve(variant):
    net = _net("22")
    r = _solution("22", "flat")
    lag = make_lagrangian(net, variant)
    assert lag.variant == variant
    lr = lag.solve(r.lam_p, r.lam_q, r.pd, r.qd)
    assert lr.success, lr.status
    assert lr.value == pytest.approx(CASE22_GLOBAL, rel=1e-6)
    free = np.setdiff1d(np.arange(net.n_bus), net.ref)
    if lag.va_bounds is not None:
        assert np.all(np.abs(lr.va[free]) <= np.pi + 1e-8)
    if lag.angle_diff_bound is not None:
        assert np.all(np.abs(lr.va[net.f_bus] - lr.va[net.t_bus]) <= lag.angle_diff_bound + 1e-8)
    for k, v in VARIANTS[variant].get("options", {}).items():
        assert lr.options[k] == v


def test_unknown_variant_lists_valid_ones():
    with pytest.raises(ValueError, match="unknown Lagrangian variant 'nope'") as exc:
        make_lagrangian(_net("22"), "nope")
    for v in VARIANTS:
        assert v in str(exc.value)


@pytest.mark.parametrize("which", ["mu_p", "mu_q", "pd"])
def test_nan_mu_or_load_refused(which):
    r = _solution("22", "flat")
    args = {"mu_p": r.lam_p.copy(), "mu_q": r.lam_q.copy(), "pd": r.pd.copy(), "qd": r.qd.copy()}
    args[which][3] = np.nan
    with pytest.raises(ValueError, match=which):
        _lagrangian("22").solve(**args)


def test_wrong_length_mu_refused():
    r = _solution("22", "flat")
    with pytest.raises(ValueError, match="mu_p must be 22 finite numbers"):
        _lagrangian("22").solve(r.lam_p[:-1], r.lam_q)


def test_single_branch_network_wb2(tmp_path):
    """WB2 (2 buses, 1 branch, 1 generator), without its flow limit: the Lagrangian builds (the
    flow block has no rows, which CasADi's row indexing of a 1x1 vector used to break) and its
    stationarity residual vanishes at the ACOPF's own multipliers."""
    from tests.conftest import BUKHSH

    src = BUKHSH / "WB2.m"
    if not src.is_file():
        pytest.skip(f"{src} not available")
    p = tmp_path / "WB2x.m"
    p.write_text(src.read_text() + "\nmpc.branch(1,6) = 0;\n")
    from acopfbench.grid.network import read_network

    net = read_network(p)
    r = ACOPF(net).solve()
    assert r.success and r.objective == pytest.approx(877.7777778, rel=1e-7)
    for variant in VARIANTS:
        lag = make_lagrangian(net, variant)
        assert lag.n_lim == 0
        assert _residual(lag, r) < STAT_RTOL
        assert lag.solve(r.lam_p, r.lam_q, r.pd, r.qd).success


def test_nan_network_reports_nan_value(monkeypatch):
    """NaN in a branch's r (past Network.validate): IPOPT stops before evaluating, with f = 0.0;
    the result's value is NaN and it is not a success."""
    from acopfbench.grid.network import Network

    net = _net("22")
    monkeypatch.setattr(Network, "validate", lambda self: self)
    r = net.r.copy()
    r[0] = np.nan
    with np.errstate(invalid="ignore"):
        lag = PartialLagrangian(dataclasses.replace(net, r=r))
    res = lag.solve(np.ones(net.n_bus), np.zeros(net.n_bus))
    assert res.status == "Invalid_Number_Detected" and not res.success
    assert np.isnan(res.value)


# ------------------------------------------------------------------------------------------------
# the split solve (voltage part and generator part apart) against the joint one
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("start", ["flat", "case"])
def test_split_and_joint_solves_agree_on_22_ring(start):
    """L_mu separates exactly (module docstring): at the global (flat) and loop-flow (case)
    solutions' multipliers the split solve reaches the joint solve's minimiser -- the same value to
    1e-7 relative, the same voltages to 1e-5 -- and its value is not higher.  The ring's costs are
    linear (200 $/h per p.u.) and its multipliers ~200, so L_mu is flat in pg and qg: there the two
    solves end at different barrier centres, which L_mu cannot tell apart."""
    r = _solution("22", start)
    split = PartialLagrangian(_net("22"), split=True).solve(r.lam_p, r.lam_q, r.pd, r.qd)
    joint = PartialLagrangian(_net("22"), split=False).solve(r.lam_p, r.lam_q, r.pd, r.qd)
    assert split.success and joint.success and split.gen_status == "Solve_Succeeded" and joint.gen_status == ""
    assert split.value == pytest.approx(joint.value, rel=1e-7)
    assert split.value <= joint.value + 1e-7 * abs(joint.value)
    for f in ("va", "vm"):
        np.testing.assert_allclose(getattr(split, f), getattr(joint, f), atol=1e-5)
    net = _net("22")
    slope = np.abs(net.cost[:, 1] - r.lam_p[net.gen_bus]) * (net.pmax - net.pmin)
    assert slope.max() < 1e-3  # $/h over a unit's whole range: the difference in pg costs nothing
    assert 0 < split.gen_iterations < split.iterations


def test_split_generator_part_is_the_closed_form_minimiser():
    """Where c2 > 0, the generator part's pg is the exact minimiser of c2 pg^2 + (c1 - mu_p) pg on
    [pmin, pmax]: clip((mu_p - c1) / (2 c2)), to IPOPT's tolerance."""
    base = _net("22")
    cost = base.cost.copy()
    cost[:, 2] = 400.0 * (1 + np.arange(base.n_gen) / base.n_gen)  # strictly convex, distinct units
    net = dataclasses.replace(base, cost=cost)
    r = ACOPF(net).solve(start="flat")
    assert r.success
    lr = PartialLagrangian(net, split=True).solve(r.lam_p, r.lam_q, r.pd, r.qd)
    assert lr.success
    c1, c2 = net.cost[:, 1], net.cost[:, 2]
    pg = np.clip((r.lam_p[net.gen_bus] - c1) / (2 * c2), net.pmin, net.pmax)
    np.testing.assert_allclose(lr.pg, pg, atol=1e-6)
