"""Tests of acopfbench/certify/certificate.py: rigorous SOC and SDP lower bounds proved from Clarabel's dual.

References: PGLib-OPF v23.07 BASELINE table (AC objective and SOC gap of PowerModels'
SOCWRPowerModel), the certified optima of ``$ACOPFBENCH_CASES/bukhsh/KNOWN_OPTIMA.md``, the IPOPT
bound of acopfbench.certify.relaxation (a second solver of the same SOC relaxation), and an independent
evaluation of the proof in rational arithmetic.
"""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction

import numpy as np
import pytest

from acopfbench.opf.acopf import ACOPF
from acopfbench.grid.cases import load_case
from acopfbench.certify.certificate import Certifier, certify, suboptimality
from acopfbench.certify.cones import chordal_cliques
from acopfbench.certify.conic import ConicRelaxation
from acopfbench.certify.proof import _into_soc, _psd_factor
from acopfbench.core.tolerances import CERTIFIED_GAP
from acopfbench.data.labelling import sample_loads
from acopfbench.core.errors import CertificateError, InputError
from acopfbench.certify.relaxation import SOCRelaxation, optimality_gap
from acopfbench.certify.wspace import RelaxationError

from tests.conftest import PGLIB_BASELINE, shared_network as _shared



@pytest.fixture(scope="module")
def net22():
    return load_case("22")


# ------------------------------------------------------------------------------------------------
# the 22-bus certificates, now proved
# ------------------------------------------------------------------------------------------------

def test_case22loop_global_labels_certified_on_sampled_loads(net22):
    """Nominal load and 20 loads of the dataset's sampler (+-1 %): the global label (ACOPF from
    flat) is certified by the rigorous SOC bound on every one (measured gaps 1.9e-11 .. 3.6e-10)."""
    ac, rel = ACOPF(net22), ConicRelaxation(net22, "soc")
    pds, qds = sample_loads(net22, range(20), 0.01, 0)
    loads = [(net22.pd, net22.qd)] + list(zip(pds, qds))
    gaps = []
    for pd, qd in loads:
        label = ac.solve(pd, qd, start="flat")
        assert label.success
        res = rel.solve(pd, qd)
        assert res.success, res.status
        gaps.append(optimality_gap(label.objective, res.lower_bound))
        assert certify(label.objective, res.lower_bound)
    assert len(gaps) == 21
    assert max(gaps) <= 1e-8  # far inside the 1e-4 certificate
    assert min(gaps) >= -1e-9  # a bound above the label would exceed its feasibility tolerance


def test_case22loop_local_label_proved_suboptimal(net22):
    res = ConicRelaxation(net22, "soc").solve()
    at_least, at_most = suboptimality(5929.14142, 4538.80093, res.lower_bound)
    assert at_least == pytest.approx(0.30632, abs=1e-5)  # 30.63 % above the global optimum
    assert 0 <= at_most - at_least < 1e-8


# ------------------------------------------------------------------------------------------------
# 39 and 118: SOC too loose, the chordal SDP certifies
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name, f_global, soc_gap, sdp_gap_max", [
    ("39", 41864.1774, 2.275e-4, 6e-5),      # measured SDP gap 5.0e-5
    ("118", 129625.026, 2.270e-3, 5e-6),     # measured SDP gap 1.8e-6
])
def test_sdp_certifies_where_soc_does_not(name, f_global, soc_gap, sdp_gap_max):
    net = load_case(name)
    ac = ACOPF(net).solve()
    assert ac.success and abs(ac.objective - f_global) / f_global < 1e-6
    soc = ConicRelaxation(net, "soc").solve()
    sdp = ConicRelaxation(net, "sdp").solve()
    assert soc.success and sdp.success
    g_soc = optimality_gap(ac.objective, soc.lower_bound)
    g_sdp = optimality_gap(ac.objective, sdp.lower_bound)
    assert g_soc == pytest.approx(soc_gap, rel=2e-3)
    assert not certify(ac.objective, soc.lower_bound)
    assert 0 <= g_sdp <= sdp_gap_max < CERTIFIED_GAP
    assert certify(ac.objective, sdp.lower_bound)
    assert sdp.lower_bound >= soc.lower_bound
    assert sdp.max_clique > 2


# ------------------------------------------------------------------------------------------------
# the published SOC gaps, with the rigorous bound; agreement with the IPOPT relaxation
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("case", sorted(PGLIB_BASELINE))
def test_pglib_rigorous_soc_gap_matches_published(case):
    net = _shared(f"pglib/{case}.m")
    f_pub, gap_pub = PGLIB_BASELINE[case]
    ac = ACOPF(net).solve()
    assert ac.success and abs(ac.objective - f_pub) / f_pub < 1e-4
    res = ConicRelaxation(net, "soc").solve()
    assert res.success, res.status
    assert res.lower_bound <= ac.objective
    assert abs(100 * optimality_gap(ac.objective, res.lower_bound) - gap_pub) <= 0.05
    ipopt = SOCRelaxation(net).solve()  # a second solver of the same relaxation
    assert res.lower_bound == pytest.approx(ipopt.lower_bound, rel=2e-6)
    sdp = ConicRelaxation(net, "sdp").solve()
    assert res.lower_bound - 1e-6 * abs(res.lower_bound) <= sdp.lower_bound <= ac.objective


# ------------------------------------------------------------------------------------------------
# the relaxations contain every AC point
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("kind", ["soc", "sdp"])
def test_lifted_ac_solution_satisfies_every_constraint(kind):
    # case30_ieee: angle limits (half-planes and LNCs) on every branch, thermal limits, taps
    net = _shared("pglib/pglib_opf_case30_ieee.m")
    ac = ACOPF(net).solve()
    rel = ConicRelaxation(net, kind)
    assert rel.n_ang == rel.n_pair and rel.n_lnc == rel.n_pair and len(rel.lim) == net.n_branch
    v = rel.cone_violation(rel.lift(ac.vm, ac.va, ac.pg, ac.qg))
    assert v["zero"] < 1e-8  # the balance at IPOPT's point
    assert v["nonneg"] == 0.0 and v["box"] == 0.0  # margins keep the AC point strictly inside
    assert v["soc"] < 1e-12 and v["psd"] < 1e-12
    # an arbitrary state within the voltage and angle limits (not an optimum, so without thermal
    # limits): Jabr's cones, the PSD blocks, the cuts and the box hold at every lifted point
    unlimited = ConicRelaxation(dataclasses.replace(net, rate_a=np.full(net.n_branch, np.inf)), kind)
    rng = np.random.default_rng(0)
    vm = rng.uniform(net.vmin, net.vmax)
    va = rng.uniform(-0.05, 0.05, net.n_bus)  # branch angle differences within +-0.1 rad < 30 degrees
    v = unlimited.cone_violation(unlimited.lift(vm, va, net.pmin, net.qmin))
    assert v["box"] == 0.0
    assert v["soc"] < 1e-12 and v["psd"] < 1e-12 and v["nonneg"] == 0.0


# ------------------------------------------------------------------------------------------------
# the proof: valid for any dual point, exact
# ------------------------------------------------------------------------------------------------

def test_bound_is_valid_for_perturbed_and_zero_duals(net22):
    """Weak duality with a box needs no dual feasibility: a perturbed dual gives a lower (but
    valid) bound, the zero dual gives exactly the cheapest generation within the limits."""
    rel = ConicRelaxation(net22, "soc")
    f_ac = ACOPF(net22).solve().objective
    import clarabel
    st = clarabel.DefaultSettings()
    for k, v in rel.clarabel_settings.items():
        setattr(st, k, v)
    sol = clarabel.DefaultSolver(rel._P, rel._q, rel._A, rel._b(net22.pd, net22.qd), rel._cones, st).solve()
    z = np.asarray(sol.z) * rel.cost_scale
    best = rel.prove(z, net22.pd, net22.qd)
    assert best <= f_ac
    rng = np.random.default_rng(3)
    for _ in range(5):
        lb = rel.prove(z * (1 + 0.05 * rng.standard_normal(len(z))), net22.pd, net22.qd)
        assert np.isfinite(lb) and lb <= best <= f_ac
    lb0 = rel.prove(np.zeros_like(z), net22.pd, net22.qd)
    c = net22.cost
    per_gen = [min(c[g, 0] + c[g, 1] * p + (c[g, 2] * p * p if c.shape[1] > 2 else 0.0)
                   for p in (net22.pmin[g], net22.pmax[g])) for g in range(net22.n_gen)]
    assert lb0 == pytest.approx(sum(per_gen), abs=1e-9)


def _independent_bound(rel, z, pd, qd) -> Fraction:
    """The proof recomputed in Fractions, entry by entry (no integer scaling)."""
    parts = rel.dual_in_cone(z)
    b_all = rel._b(pd, qd)
    r = [Fraction(float(v)) for v in rel.c1]
    const = sum((Fraction(float(c)) for c in rel.net.cost[:, 0]), Fraction(0))
    for blk, (off, size), (what, val) in zip(rel.blocks, rel._offsets, parts):
        if what == "vec":
            zf = [Fraction(float(v)) for v in val]
            for i in range(size):
                const -= Fraction(float(b_all[off + i])) * zf[i]
        else:
            lmat, n = val
            lf = [[Fraction(float(lmat[a, k])) for k in range(n)] for a in range(n)]
            zf = [sum((lf[a][k] * lf[c][k] for k in range(n)), Fraction(0)) for a in range(n) for c in range(n)]
        for row, col, v in zip(blk.rows.tolist(), blk.cols.tolist(), blk.vals.tolist()):
            r[col] += Fraction(v) * zf[row]
    total = const
    for j in range(rel.nx):
        lo, hi, a2 = Fraction(float(rel.lb[j])), Fraction(float(rel.ub[j])), Fraction(float(rel.c2[j]))
        cands = [lo, hi]
        if a2 > 0:
            xs = -r[j] / (2 * a2)
            if lo <= xs <= hi:
                cands.append(xs)
        total += min(a2 * x * x + r[j] * x for x in cands)
    return total


@pytest.mark.parametrize("kind", ["soc", "sdp"])
def test_proof_is_exact(kind):
    net = _shared("pglib/pglib_opf_case5_pjm.m")  # quadratic costs, thermal limits, angle cuts
    rel = ConicRelaxation(net, kind)
    import clarabel
    st = clarabel.DefaultSettings()
    for k, v in rel.clarabel_settings.items():
        setattr(st, k, v)
    sol = clarabel.DefaultSolver(rel._P, rel._q, rel._A, rel._b(net.pd, net.qd), rel._cones, st).solve()
    z = np.asarray(sol.z) * rel.cost_scale
    got = rel.prove(z, net.pd, net.qd)
    want = _independent_bound(rel, z, net.pd, net.qd)
    assert Fraction(got) <= want  # rounded down ...
    assert Fraction(math.nextafter(got, math.inf)) > want  # ... by less than one ulp


def test_dual_cone_moves_are_exact():
    z = _into_soc(np.array([0.1, 0.3, 0.4]))
    assert Fraction(z[0]) ** 2 >= Fraction(z[1]) ** 2 + Fraction(z[2]) ** 2
    assert z[0] == pytest.approx(0.5, rel=1e-15)
    inside = np.array([2.0, 0.3, 0.4])
    assert np.array_equal(_into_soc(inside), inside)
    # the floating-point shortcut decides only what the exact test would: on vectors at, just inside and
    # just outside the cone's boundary (one ulp), and with tiny and huge entries, the same output
    from acopfbench.certify import proof
    rng = np.random.default_rng(0)
    for scale in (1e-200, 1e-3, 1.0, 1e120, 1e200):
        for _ in range(200):
            unit = rng.normal(size=int(rng.integers(1, 5)))
            tail, t = unit * scale, float(np.sqrt(np.dot(unit, unit))) * scale  # ||tail||, within rounding
            for z0 in (t, math.nextafter(t, 0), math.nextafter(t, math.inf), t * (1 + 1e-13), t * (1 + 1e-11)):
                z = np.concatenate([[z0], tail])
                fast = _into_soc(z)
                with pytest.MonkeyPatch.context() as mp:
                    mp.setattr(proof, "_soc_holds_in_floats", lambda t, tail: False)
                    exact = _into_soc(z)
                assert np.array_equal(fast, exact), (z0, tail)
                assert Fraction(fast[0]) ** 2 >= sum(Fraction(v) ** 2 for v in fast[1:])
    # the integer test and the all-blocks-at-once path give what Fractions alone give, row for row
    def by_fractions(z):
        tail = sum((Fraction(v) ** 2 for v in z[1:]), Fraction(0))
        t = max(float(z[0]), 0.0)
        if Fraction(t) ** 2 < tail:
            num, den = tail.numerator, tail.denominator  # sqrt to 64 bits by integers, whatever the magnitude
            k = max(0, 64 - (num * den).bit_length() // 2)
            t = float(Fraction(math.isqrt((num * den) << (2 * k)), den << k))
            while Fraction(t) ** 2 < tail:
                t = math.nextafter(t, math.inf)
            while t > 0 and Fraction(math.nextafter(t, 0)) ** 2 >= tail:
                t = math.nextafter(t, 0)
        return np.concatenate([[t], z[1:]])
    for size in (1, 3, 4):
        rows = []
        for scale in (1e-200, 1e-3, 1.0, 1e120):
            for _ in range(60):
                unit = rng.normal(size=size - 1)
                t = float(np.sqrt(np.dot(unit, unit))) * scale
                for z0 in (t, math.nextafter(t, 0), math.nextafter(t, math.inf), -t, t * (1 + 1e-11)):
                    rows.append(np.concatenate([[z0], unit * scale]))
        zs = np.array(rows)
        got = proof._socs_into_cone(zs)
        for z, g in zip(zs, got):
            assert np.array_equal(g, by_fractions(z)), z
            assert proof._soc_holds_exactly(max(float(z[0]), 0.0), z[1:].tolist()) == (
                Fraction(max(float(z[0]), 0.0)) ** 2 >= sum((Fraction(v) ** 2 for v in z[1:]), Fraction(0)))
    # an indefinite 2 x 2 (svec: z00, sqrt2 z01, z11) gets a factor of a PSD neighbour
    l = _psd_factor(np.array([1.0, np.sqrt(2) * 1.0000001, 1.0]), 2)
    assert np.allclose(l @ l.T, [[1, 1], [1, 1]], atol=1e-6)


# ------------------------------------------------------------------------------------------------
# chordal extension, failures, settings
# ------------------------------------------------------------------------------------------------

def test_chordal_cliques_of_a_ring():
    n = 8
    ring = [(i, (i + 1) % n) for i in range(n)]
    cliques, fill = chordal_cliques(n, ring)
    assert len(fill) == n - 3 and len(cliques) == n - 2 and all(len(c) == 3 for c in cliques)
    for i, j in ring:
        assert any(i in c and j in c for c in cliques)
    tree = [(0, 1), (1, 2), (1, 3)]
    cliques, fill = chordal_cliques(4, tree)
    assert fill == [] and sorted(map(tuple, cliques)) == [(0, 1), (1, 2), (1, 3)]


def test_infeasible_load_is_recorded_not_raised(net22):
    res = ConicRelaxation(net22, "soc").solve(50 * net22.pd, 50 * net22.qd)
    assert res.status != "Solved"
    assert res.summary()["status"] == res.status
    if res.success:  # any proved bound is valid; on an infeasible problem it may be anything finite
        assert np.isfinite(res.lower_bound)
    else:
        assert np.isnan(res.lower_bound)


def test_bad_settings_are_input_errors(net22):
    with pytest.raises(CertificateError, match="unknown relaxation kind 'qc'"):
        ConicRelaxation(net22, "qc")
    with pytest.raises(InputError, match="unknown Clarabel setting 'tol_gapp'"):
        ConicRelaxation(net22, "soc", {"tol_gapp": 1e-8})
    concave = dataclasses.replace(net22, cost=np.c_[net22.cost[:, :2], -np.ones(net22.n_gen)])
    with pytest.raises(RelaxationError, match="negative quadratic"):
        ConicRelaxation(concave, "soc")


def test_settings_name_what_determines_the_bound(net22):
    s = ConicRelaxation(net22, "sdp").settings()
    assert s["kind"] == "sdp_conic_dual" and s["version"] >= 1 and s["clarabel"]["tol_feas"] == 1e-9


def test_certifier_escalates_to_sdp_where_soc_is_loose():
    net = load_case("39")
    f = ACOPF(net).solve().objective
    cert = Certifier(net)
    res, gap, ok = cert.certify(f)
    assert ok and res.kind == "sdp" and 0 <= gap <= 6e-5
    assert set(cert.relaxations) == {"soc", "sdp"}
    res, gap, ok = Certifier(net, kinds=("soc",)).certify(f)
    assert not ok and res.kind == "soc" and gap == pytest.approx(2.275e-4, rel=2e-3)
    no_label = Certifier(net)
    res, gap, ok = no_label.certify(float("nan"))
    assert not ok and np.isnan(gap) and res.kind == "soc" and res.success and set(no_label.relaxations) == {"soc"}
    assert Certifier(net).settings()["relaxations"][1]["kind"] == "sdp_conic_dual"
    with pytest.raises(CertificateError, match="'qc'"):
        Certifier(net, kinds=("soc", "qc"))


@pytest.mark.parametrize("kind", ["soc", "sdp"])
def test_an_infeasible_relaxation_gives_no_bound(kind):
    """WB2 at 1.4x its load is beyond its loadability: Clarabel reports PrimalInfeasible, and the
    number proved from its infeasibility ray (2461.75 SOC, 2352.34 SDP before this rule) is no
    bound: success False, lower_bound NaN, ``infeasible`` True; at nominal load a bound as before."""
    net = _shared("bukhsh/WB2.m")
    rel = ConicRelaxation(net, kind)
    res = rel.solve(net.pd * 1.4, net.qd * 1.4)
    assert res.status == "PrimalInfeasible" and res.infeasible
    assert not res.success and math.isnan(res.lower_bound) and math.isnan(res.bound_loss)
    nominal = rel.solve()
    assert nominal.success and not nominal.infeasible and nominal.lower_bound == pytest.approx(877.78, abs=0.01)
    _, gap, certified = Certifier(net, kinds=(kind,)).certify(900.0, net.pd * 1.4, net.qd * 1.4)
    assert math.isnan(gap) and not certified


def test_a_bound_above_the_cost_ceiling_proves_infeasibility():
    """A rigorous bound above the largest cost any dispatch within the generator limits can have
    (cost_ceiling: convex quadratic costs, so each generator's maximum is at an end of its box)
    proves the ACOPF infeasible: no bound reported, ``infeasible_by`` "bound".  Seen on
    pglib_opf_case1354_pegase under glocal (sample 1: Clarabel NumericalError, bound 5.2e17
    against a ceiling of 3.23e6); here the ceiling is lowered below WB2's nominal bound."""
    from acopfbench.certify.conic import cost_ceiling
    net = _shared("bukhsh/WB2.m")
    per_gen = [max(np.polyval(net.cost[g][::-1], net.pmin[g]), np.polyval(net.cost[g][::-1], net.pmax[g]))
               for g in range(net.n_gen)]
    assert cost_ceiling(net) == pytest.approx(sum(per_gen), rel=1e-12)
    rel = ConicRelaxation(net, "soc")
    nominal = rel.solve()
    assert nominal.success and not nominal.infeasible and nominal.infeasible_by == ""
    assert nominal.lower_bound < rel.ceiling
    rel.ceiling = nominal.lower_bound / 2
    res = rel.solve()
    assert res.infeasible and res.infeasible_by == "bound" and not res.success and math.isnan(res.lower_bound)
    assert res.status == nominal.status  # Clarabel's own status is kept
