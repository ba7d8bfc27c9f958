"""The CasADi/IPOPT ACOPF against independent references: MATPOWER's published optima, PYPOWER's
``runopf`` (a second solver fed the file's own tables), the certified optima of the paper's networks,
and the MIPS solutions (objective and LAM_P) archived with the Bukhsh cases."""

from __future__ import annotations

import dataclasses
import functools
import re
from pathlib import Path

import numpy as np
import pytest

from acopfbench.grid import matpower as mp
from acopfbench.opf.acopf import ACOPF, lmp_mwh
from acopfbench.opf.start import NEAR_START_OPTIONS, Start, StartError, flat_start, primal_start
from acopfbench.grid.network import read_network

from tests.conftest import (BASE_MATPOWER, BUKHSH, MIPS_S, PGLIB, case_files, pypower_ppc, pypower_runopf,
                       requires_cases)

pytestmark = requires_cases

RTOL = 1e-5  # agreement required with an independent reference optimum

# MATPOWER's published ACOPF optima, $/h, as printed (2 decimals): KNOWN_OPTIMA.md.
MATPOWER_PUBLISHED = {"case9": 5296.69, "case30": 576.89, "case39": 41864.18, "case57": 41737.79,
                      "case118": 129660.69, "case300": 719725.08}

# Certified / archived optima of the paper's networks, $/h (KNOWN_OPTIMA.md; 9 significant digits).
CASE22_GLOBAL, CASE22_LOOPFLOW, CASE118MOD_GLOBAL = 4538.80093, 5929.14142, 129625.026

# PYPOWER's runopf on these takes seconds (PIPS in pure Python); ours stays well under one.  Slow:
# the 179-300-bus cases, and (2-4 s each) the pglib and PEGASE networks of 60-200 buses; the fast
# suite keeps every network below 60 buses and MATPOWER's case118.
HEAVY = {"case300", "pglib_opf_case179_goc", "pglib_opf_case240_pserc", "pglib_opf_case300_ieee",
         "pglib_opf_case60_c", "pglib_opf_case73_ieee_rts", "pglib_opf_case89_pegase", "case89pegase",
         "pglib_opf_case118_ieee", "pglib_opf_case162_ieee_dtc", "pglib_opf_case197_snem",
         "pglib_opf_case200_activ"}


def _casadi_safe(net):
    """The network under a name CasADi accepts for a Function (see
    test_case_name_with_double_underscore_builds: the package does not sanitise it yet)."""
    name = re.sub(r"_+", "_", re.sub(r"\W", "_", net.name)).strip("_")
    return net if name == net.name else dataclasses.replace(net, name=name)


@functools.lru_cache(maxsize=None)
def _acopf(path: Path) -> ACOPF:
    return ACOPF(_casadi_safe(read_network(path)))


def _rel(a, b):
    return abs(a - b) / abs(b)


def _mips(name: str):
    """Archived MATPOWER-MIPS solution: bus and gen result tables, objective."""
    bus = np.loadtxt(MIPS_S / f"{name}_bus.csv", delimiter=",", ndmin=2)
    gen = np.loadtxt(MIPS_S / f"{name}_gen.csv", delimiter=",", ndmin=2)
    obj = float((MIPS_S / f"{name}_obj.csv").read_text())
    return bus, gen, obj


def _start_at(m: ACOPF, bus: np.ndarray, gen: np.ndarray, options=None) -> Start:
    net = m.net
    assert np.array_equal(bus[:, mp.BUS_I], net.bus_ids)
    b = net.base_mva
    return primal_start(m, bus[:, mp.VM], np.deg2rad(bus[:, mp.VA]), gen[net.gen_rows, mp.PG] / b,
                        gen[net.gen_rows, mp.QG] / b, options=options)


# ------------------------------------------------------------------------------------------------
# 2. Standard cases: MATPOWER's published optima and PYPOWER
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(MATPOWER_PUBLISHED))
def test_matpower_published_optimum(name):
    """Within 1e-5 relative, and at the printed precision: +-0.005 (2 decimals) plus 1e-7 relative
    for MIPS's own stopping tolerance -- case300's 719725.08 is 0.019 (2.6e-8) below what both
    IPOPT and PYPOWER's PIPS reach (719725.099), which a bare +-0.005 would call a mismatch."""
    r = _acopf(BASE_MATPOWER / f"{name}.m").solve()
    ref = MATPOWER_PUBLISHED[name]
    assert r.success, r.status
    assert _rel(r.objective, ref) <= RTOL
    assert abs(r.objective - ref) <= 0.005 + 1e-7 * ref, (r.objective, ref)


def _reference_cases():
    out = []
    for p in case_files(BASE_MATPOWER) + case_files(PGLIB):
        marks = [pytest.mark.slow] if p.stem in HEAVY else []
        out.append(pytest.param(p, marks=marks, id=p.stem))
    return out


@pytest.mark.parametrize("path", _reference_cases())
def test_optimum_matches_pypower(path):
    """Same optimum as PYPOWER's runopf (PIPS, MATPOWER's default tolerances) on the file's own
    tables; LAM_P agrees to 1e-3 of its largest value (PIPS stops at 1e-6 scaled KKT residuals,
    which leaves its multipliers good to a few 1e-4; observed <= 3e-4)."""
    m = _acopf(path)
    r = m.solve()
    rp = pypower_runopf(pypower_ppc(m.net.case))
    assert r.success, r.status
    assert rp["success"], "PYPOWER did not converge"
    assert _rel(r.objective, rp["f"]) <= RTOL, (r.objective, rp["f"])
    keep = m.net.case.bus[:, mp.BUS_TYPE] != mp.NONE
    lam_ref = rp["bus"][keep, mp.LAM_P]
    lam = lmp_mwh(r.lam_p, m.net.base_mva)
    assert np.max(np.abs(lam - lam_ref)) <= 1e-3 * np.max(np.abs(lam_ref))


@pytest.mark.slow  # 4-5 s on a 197-bus network: make test-slow, so that make test stays under 3 min
def test_case197_bound_relaxation():
    """Why ACOPF_IPOPT_OPTIONS sets bound_relax_factor = 0: with IPOPT's default 1e-8, pglib
    case197_snem's optimum is 3e-5 below PYPOWER's, because 4 generators costing ~1000-1200 $/h per
    p.u. sit 1e-8 p.u. below pmin = 0.  Without the relaxation it matches PYPOWER to 1e-5, the
    bounds hold exactly, and PYPOWER's own point is feasible for our model."""
    m = _acopf(PGLIB / "pglib_opf_case197_snem.m")
    net = m.net
    rp = pypower_runopf(pypower_ppc(net.case))
    assert m.merged_options(None)["bound_relax_factor"] == 0.0
    relaxed = m.solve(options={"bound_relax_factor": 1e-8})
    dear = net.cost[:, 1] > 100  # the 4 generators at 12.02 and 9.92 $/MWh (others 0.001), pmin = 0
    assert dear.sum() == 4 and np.all(net.pmin[dear] == 0)
    assert np.all((relaxed.pg[dear] < 0) & (relaxed.pg[dear] > -2e-8))
    assert relaxed.objective < rp["f"] and _rel(relaxed.objective, rp["f"]) > 2e-5
    r0 = m.solve()
    assert r0.success and np.all(r0.pg >= net.pmin)
    assert _rel(r0.objective, rp["f"]) <= RTOL
    b = net.base_mva
    x_pp = m.pack(np.deg2rad(rp["bus"][:, mp.VA]), rp["bus"][:, mp.VM], rp["gen"][:, mp.PG] / b,
                  rp["gen"][:, mp.QG] / b)
    assert m.violation(x_pp, net.pd, net.qd) < 1e-3  # PIPS's feasibility is relative (1e-6 scaled)
    # PIPS started from the relaxed solution goes back up to the unrelaxed optimum
    ppc = pypower_ppc(net.case)
    ppc["bus"][:, mp.VM], ppc["bus"][:, mp.VA] = relaxed.vm, np.rad2deg(relaxed.va)
    ppc["gen"][net.gen_rows, mp.PG], ppc["gen"][net.gen_rows, mp.QG] = relaxed.pg * b, relaxed.qg * b
    rp_ours = pypower_runopf(ppc, start_from_case=True)
    assert rp_ours["success"]
    assert _rel(rp_ours["f"], r0.objective) <= RTOL < _rel(rp_ours["f"], relaxed.objective)


def test_out_of_service_elements_match_pypower(tmp_path):
    """case9 with gen 2 and branch 3 (5-6) switched off: both solvers drop them (7420.70 $/h)."""
    p = tmp_path / "case9_oos.m"
    p.write_text((BASE_MATPOWER / "case9.m").read_text() + "\nmpc.gen(2,8) = 0;\nmpc.branch(3,11) = 0;\n")
    net = read_network(p)
    r = ACOPF(net).solve()
    rp = pypower_runopf(pypower_ppc(net.case))
    assert r.success and rp["success"]
    assert _rel(r.objective, rp["f"]) <= RTOL
    assert r.objective > 5296.69 * 1.01  # losing the cheapest unit costs more than case9's optimum
    np.testing.assert_allclose(r.pg * net.base_mva, rp["gen"][[0, 2], mp.PG], rtol=1e-4, atol=1e-3)


# ------------------------------------------------------------------------------------------------
# 3. The paper's networks: certified optima and the 22-bus loop-flow solution
# ------------------------------------------------------------------------------------------------

def _winding(net, va) -> float:
    """Sum of the branch angle differences round the ring, each wrapped into (-pi, pi], in turns."""
    d = va[net.f_bus] - va[net.t_bus]
    return float(np.sum(np.angle(np.exp(1j * d))) / (2 * np.pi))


def test_case22loop_global_from_flat_start():
    m = _acopf(BUKHSH / "case22loop.m")
    r = m.solve(start="flat")
    assert r.success
    assert _rel(r.objective, CASE22_GLOBAL) <= 1e-7
    assert abs(_winding(m.net, r.va)) < 1e-9


@pytest.mark.parametrize("direction", [-1, 1])
def test_case22loop_loop_flow_from_winding_start(direction):
    """va_k = -+2 pi k/22 along the ring (buses 1..22, then back to 1) gives the local solution
    whose angles wind once round the ring, 30.6 % above the global one."""
    m = _acopf(BUKHSH / "case22loop.m")
    net = m.net
    assert net.bus_ids.tolist() == list(range(1, 23))
    ring = list(zip(net.int2ext(net.f_bus), net.int2ext(net.t_bus)))
    assert ring == [(k, k % 22 + 1) for k in range(1, 23)]
    va = direction * 2 * np.pi * np.arange(22) / 22
    r = m.solve(start=primal_start(m, np.ones(22), va, kind="winding"))
    assert r.success and r.start == "winding"
    assert _rel(r.objective, CASE22_LOOPFLOW) <= 1e-7
    assert _winding(net, r.va) == pytest.approx(-direction, abs=1e-9)


def test_case118mod_certified_optimum():
    r = _acopf(BUKHSH / "case118mod.m").solve(start="flat")
    assert r.success
    assert _rel(r.objective, CASE118MOD_GLOBAL) <= 1e-7


# ------------------------------------------------------------------------------------------------
# 4.-5. Bukhsh local-optimum cases: MIPS reference solutions (objective, LAM_P), and every file solves
# ------------------------------------------------------------------------------------------------

MIPS_CASES = sorted(p.name[: -len("_obj.csv")] for p in MIPS_S.glob("*_obj.csv")) if MIPS_S.is_dir() else []


def _half_ulp5(v):
    """Half a unit in the 5th significant digit: the rounding of MATLAB's csvwrite (5 digits)."""
    a = np.abs(v)
    return np.where(a > 0, 0.5 * 10.0 ** (np.floor(np.log10(np.where(a > 0, a, 1.0))) - 4), 0.0)


@pytest.mark.parametrize("name", MIPS_CASES)
def test_mips_reference_solution(name):
    """From the archived MIPS solution's own Vm, Va, Pg, Qg we reach its local optimum, and our
    lam_p (converted by lmp_mwh) is its LAM_P.

    Tolerances: the objective is printed to 9 significant digits, so 1e-7 relative leaves room only
    for the two solvers' stopping tolerances.  LAM_P is printed by csvwrite to 5 significant
    digits, so each entry may be off by half a unit in its 5th digit (up to 5e-5 relative) from the
    rounding alone; to that we add 1e-5 of the largest |LAM_P| for MIPS's and IPOPT's convergence
    (1e-6 and 1e-8 scaled KKT residuals).  Observed: at most 0.65 of this on every bus but one."""
    m = _acopf(BUKHSH / f"{name}.m")
    bus, gen, obj = _mips(name)
    r = m.solve(start=_start_at(m, bus, gen))
    assert r.success, r.status
    assert _rel(r.objective, obj) <= 1e-7, (r.objective, obj)
    lam = lmp_mwh(r.lam_p, m.net.base_mva)
    lam_ref = bus[:, mp.LAM_P]
    tol = _half_ulp5(lam_ref) + 1e-5 * np.max(np.abs(lam_ref))
    bad = np.flatnonzero(np.abs(lam - lam_ref) > tol)
    if name == "case300mod":
        # Bus 250 (Pd zeroed by the file's last statement, Vm at its 0.94 lower bound): MIPS's
        # archived LAM_P is 35.696, we get 35.632.  The finite difference of our optimal cost in
        # that bus's load is 35.632 too (test_case300mod_bus250_lmp_by_finite_difference), and
        # PYPOWER's PIPS gives 35.632: the archived value is the odd one out.
        assert m.net.int2ext(bad).tolist() == [250]
        return
    assert bad.size == 0, {int(m.net.bus_ids[i]): (lam[i], lam_ref[i]) for i in bad}


def test_case300mod_bus250_lmp_by_finite_difference():
    """d(optimal cost)/d(pd_250) by central differences (+-0.01 MW) equals our lam_p there."""
    name = "case300mod"
    m = _acopf(BUKHSH / f"{name}.m")
    bus, gen, _ = _mips(name)
    start = _start_at(m, bus, gen, options=NEAR_START_OPTIONS)
    r = m.solve(start=start)
    i = int(m.net.ext2int(250)[0])
    h = 1e-4  # p.u.
    cost = []
    for s in (1, -1):
        pd = m.net.pd.copy()
        pd[i] += s * h
        rs = m.solve(pd=pd, start=start, options={"tol": 1e-10})
        assert rs.success
        cost.append(rs.objective)
    fd = (cost[0] - cost[1]) / (2 * h)
    b = m.net.base_mva
    assert fd / b == pytest.approx(r.lam_p[i] / b, abs=2e-3)
    assert abs(fd / b - bus[i, mp.LAM_P]) > 0.05  # and not the archived 35.696


def _bukhsh_files():
    return case_files(BUKHSH) + case_files(BUKHSH / "nesta")


@pytest.mark.parametrize("path", _bukhsh_files(), ids=lambda p: p.stem)
def test_bukhsh_case_solves(path):
    """Every Bukhsh file solves from a flat start or from the file's own point; where a MIPS
    reference exists, each start either reaches that local optimum (to 1e-7) or a clearly different
    one (more than 0.1 % away), never something in between."""
    m = _acopf(path)
    results = {s: m.solve(start=s) for s in ("flat", "case")}
    assert any(r.success for r in results.values()), {s: r.status for s, r in results.items()}
    if path.stem in MIPS_CASES:
        _, _, obj = _mips(path.stem)
        for s, r in results.items():
            if r.success:
                d = _rel(r.objective, obj)
                assert d <= 1e-7 or d > 1e-3, (s, r.objective, obj)


WB2_OPTIMA = (877.7777778, 905.7282399)  # WB2's two archive optima ($/h), global first


@pytest.mark.parametrize("extra", ["", "mpc.branch(1,6) = 0;\n", "mpc.branch(1,12) = -80;\nmpc.branch(1,13) = 80;\n"],
                         ids=["as-is", "no-flow-limit", "angle-limits"])
def test_single_branch_network_builds_and_solves(tmp_path, extra):
    """One branch and one generator: every constraint block has 0 or 1 rows (a 1x1 CasADi vector
    indexed by an empty list is 1x0; without the flow limit the ACOPF used to fail to build)."""
    p = tmp_path / "WB2x.m"
    p.write_text((BUKHSH / "WB2.m").read_text() + "\n" + extra)
    m = ACOPF(read_network(p))
    assert (m.n_lim, m.n_ang) == ((0 if "(1,6)" in extra else 1), (1 if "(1,12)" in extra else 0))
    r = m.solve()
    assert r.success, r.status
    assert _rel(r.objective, WB2_OPTIMA[0]) < 1e-7
    from acopfbench.discovery.search import discover

    found = [o.objective for o in discover(m.net, seed=0).optima]  # flat, random and uniform starts
    assert len(found) == 2 and all(_rel(a, b) < 1e-7 for a, b in zip(sorted(found), WB2_OPTIMA)), found


def test_case_name_with_double_underscore_builds():
    ACOPF(read_network(BUKHSH / "nesta" / "nesta_case9_bgm__nco.m"))


# ------------------------------------------------------------------------------------------------
# 6. Bad input
# ------------------------------------------------------------------------------------------------

def test_infeasible_load_reports_failure():
    m = _acopf(BASE_MATPOWER / "case9.m")
    r = m.solve(pd=5 * m.net.pd, qd=5 * m.net.qd)
    assert not r.success
    assert r.status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert r.status == "Infeasible_Problem_Detected"
    assert r.max_violation > 1e-2
    assert r.iterations > 0 and np.all(r.pd == 5 * m.net.pd)
    assert m.solve().success  # the same object still solves the nominal case


def _no_ipopt(m, monkeypatch):
    calls = []
    monkeypatch.setattr(m, "solver", lambda *a, **k: calls.append(a) or pytest.fail("IPOPT was called"))
    return calls


@pytest.mark.parametrize("bad", ["nan", "inf", "short", "long", "lam_g_nan", "lam_x_short"])
def test_bad_start_refused_before_ipopt(monkeypatch, bad):
    m = ACOPF(read_network(BASE_MATPOWER / "case9.m"))
    st = flat_start(m)
    x0 = st.x0.copy()
    if bad == "nan":
        x0[3] = np.nan
        st = Start("bad", x0)
    elif bad == "inf":
        x0[-1] = np.inf
        st = Start("bad", x0)
    elif bad == "short":
        st = Start("bad", x0[:-1])
    elif bad == "long":
        st = Start("bad", np.r_[x0, 0.0])
    elif bad == "lam_g_nan":
        st = Start("bad", x0, lam_g0=np.full(m.ng_constraints, np.nan))
    else:
        st = Start("bad", x0, lam_x0=np.zeros(m.nx - 1))
    calls = _no_ipopt(m, monkeypatch)
    with pytest.raises(StartError, match="case9"):
        m.solve(start=st)
    assert not calls


def test_bad_primal_start_and_kind_refused(monkeypatch):
    m = ACOPF(read_network(BASE_MATPOWER / "case9.m"))
    calls = _no_ipopt(m, monkeypatch)
    with pytest.raises(StartError, match="vm has NaN"):
        primal_start(m, np.full(9, np.nan), np.zeros(9))
    with pytest.raises(StartError, match="va has 8 entries"):
        primal_start(m, np.ones(9), np.zeros(8))
    with pytest.raises(StartError, match="unknown start"):
        m.solve(start="warm-ish")
    with pytest.raises(ValueError, match="loads"):
        m.solve(pd=np.ones(8))
    assert not calls


# ------------------------------------------------------------------------------------------------
# 7. NaN at the returned point: NaN objective and violation, never 0.0 (max(0.0, nan) is 0.0)
# ------------------------------------------------------------------------------------------------

class _FakeSolver:
    """Stands in for the IPOPT function: returns the given point with IPOPT's status."""

    def __init__(self, x, status, f=0.0):
        self.x, self.status, self.f = x, status, f

    def __call__(self, **kw):
        n_g = len(kw["lbg"])
        return {"x": self.x, "f": self.f, "lam_g": np.zeros(n_g), "lam_x": np.zeros(len(self.x))}

    def stats(self):
        return {"return_status": self.status, "iter_count": 3, "t_wall_total": 1e-3}


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nan_or_inf_point_reports_nan(monkeypatch, bad):
    m = _acopf(BASE_MATPOWER / "case9.m")
    good = m.solve()
    x = good.x.copy()
    x[m.i_vm.start + 3] = bad
    assert np.isnan(m.violation(x, m.net.pd, m.net.qd))
    monkeypatch.setattr(m, "solver", lambda *a, **k: _FakeSolver(x, "Solve_Succeeded", f=good.objective))
    r = m.solve()
    assert r.status == "Solve_Succeeded" and not r.success  # IPOPT's word is not enough
    assert np.isnan(r.objective) and np.isnan(r.max_violation)


def test_ipopt_stopping_before_evaluation_reports_nan(monkeypatch):
    """NaN in a branch's r or in a cost coefficient (built past Network.validate, which refuses
    both): IPOPT stops at Invalid_Number_Detected with x = 0 and f = 0.0; the result says NaN
    where the values at that point are NaN, and never success."""
    from acopfbench.grid.network import Network

    net = read_network(BASE_MATPOWER / "case9.m")
    monkeypatch.setattr(Network, "validate", lambda self: self)
    r_bad, cost_bad = net.r.copy(), net.cost.copy()
    r_bad[2], cost_bad[1, 1] = np.nan, np.nan
    with np.errstate(invalid="ignore"):
        res_r = ACOPF(dataclasses.replace(net, r=r_bad)).solve()
    assert res_r.status == "Invalid_Number_Detected" and not res_r.success
    assert np.isnan(res_r.objective) and np.isnan(res_r.max_violation)
    res_c = ACOPF(dataclasses.replace(net, cost=cost_bad)).solve()
    assert res_c.status == "Invalid_Number_Detected" and not res_c.success
    assert np.isnan(res_c.objective)
    assert res_c.max_violation > 1.0  # x = 0: the loads are not served (a real, finite violation)
