"""The per-unit Network: units, index maps, what is dropped, admittances against PYPOWER's makeYbus,
and the cases it refuses."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from acopfbench.grid import matpower as mp
from acopfbench.grid.network import from_case, read_network
from acopfbench.core.errors import NetworkError
from acopfbench.grid.matpower import parse_case

from tests.conftest import BASE_MATPOWER, PGLIB, requires_cases

pytestmark = requires_cases

CASE9 = BASE_MATPOWER / "case9.m"


def _case9_variant(tmp_path, extra: str = "", name: str = "case9x.m", replace: tuple[str, str] | None = None):
    text = CASE9.read_text()
    if replace:
        assert replace[0] in text
        text = text.replace(*replace)
    p = tmp_path / name
    p.write_text(text + "\n" + extra)
    return p


# ------------------------------------------------------------------------------------------------
# Units
# ------------------------------------------------------------------------------------------------

def test_per_unit_conversion_case9():
    net = read_network(CASE9)
    assert net.base_mva == 100
    # bus 5: "5 1 90 30 ...", bus 9: "9 1 125 50 ..."
    assert net.pd[4] == pytest.approx(0.90) and net.qd[4] == pytest.approx(0.30)
    assert net.pd[8] == pytest.approx(1.25) and net.qd[8] == pytest.approx(0.50)
    np.testing.assert_allclose(net.vmin, 0.9)
    np.testing.assert_allclose(net.vmax, 1.1)
    # gen 1: "1 72.3 27.03 300 -300 1.04 100 1 250 10"
    assert (net.pmin[0], net.pmax[0], net.qmin[0], net.qmax[0]) == pytest.approx((0.10, 2.50, -3.0, 3.0))
    assert net.pg0[0] == pytest.approx(0.723) and net.vg[0] == pytest.approx(1.04)
    # gencost 1: "2 1500 0 3 0.11 5 150" -> 150 + 5 P + 0.11 P^2 with P in MW = 150 + 500 p + 1100 p^2
    np.testing.assert_allclose(net.cost[0], [150, 500, 1100], rtol=1e-15)
    assert net.total_cost(net.pmax) == pytest.approx(
        sum(c0 + c1 * p + c2 * p**2 for (c2, c1, c0), p in zip([(0.11, 5, 150), (0.085, 1.2, 600), (0.1225, 1, 335)],
                                                                [250, 300, 270])))
    # branch 3: "5 6 0.039 0.17 0.358 150 ..." ; limits -360/360 mean no angle limit
    assert (net.r[2], net.x[2], net.b[2], net.rate_a[2]) == pytest.approx((0.039, 0.17, 0.358, 1.5))
    np.testing.assert_array_equal(net.tap, 1.0)
    assert not net.has_angle_limits.any()
    assert net.ref.tolist() == [0]


def test_per_unit_uses_the_files_base(tmp_path):
    net = read_network(_case9_variant(tmp_path, replace=("mpc.baseMVA = 100;", "mpc.baseMVA = 50;")))
    assert net.pd[4] == pytest.approx(90 / 50)
    assert net.pmax[0] == pytest.approx(250 / 50)
    assert net.rate_a[2] == pytest.approx(150 / 50)
    np.testing.assert_allclose(net.cost[0], [150, 5 * 50, 0.11 * 50**2], rtol=1e-15)


def test_degrees_taps_and_unlimited_flows(tmp_path):
    net = read_network(PGLIB / "pglib_opf_case300_ieee.m")
    case = net.case
    br = case.branch[net.branch_rows]
    np.testing.assert_allclose(net.shift, br[:, mp.SHIFT] * np.pi / 180)
    np.testing.assert_allclose(net.tap, np.where(br[:, mp.TAP] == 0, 1.0, br[:, mp.TAP]))
    np.testing.assert_allclose(net.va0, case.bus[:, mp.VA] * np.pi / 180)
    np.testing.assert_allclose(net.angmax[net.has_angle_limits], br[net.has_angle_limits, mp.ANGMAX] * np.pi / 180)
    assert np.any(net.shift != 0) and np.any(net.tap != 1)
    net = read_network(BASE_MATPOWER / "case118.m")  # rateA = 0 everywhere: unlimited
    assert np.all(np.isinf(net.rate_a)) and not net.has_flow_limits.any()


@pytest.mark.parametrize("path", [PGLIB / "pglib_opf_case300_ieee.m", BASE_MATPOWER / "case89pegase.m",
                                  BASE_MATPOWER / "case300.m"], ids=lambda p: p.stem)
def test_ybus_matches_pypower_makeybus(path):
    """Admittances (taps, phase shifters, line charging, bus shunts) against PYPOWER's makeYbus,
    built from the file's own tables."""
    from pypower.ext2int import ext2int
    from pypower.makeYbus import makeYbus

    from tests.conftest import pypower_ppc

    net = read_network(path)
    ppc = ext2int(pypower_ppc(net.case))
    yb_ref, yf_ref, yt_ref = makeYbus(ppc["baseMVA"], ppc["bus"], ppc["branch"])
    yb, yf, yt = net.ybus()
    scale = abs(yb_ref).max()
    assert abs(yb - yb_ref).max() <= 1e-12 * scale
    assert abs(yf - yf_ref).max() <= 1e-12 * scale
    assert abs(yt - yt_ref).max() <= 1e-12 * scale


# ------------------------------------------------------------------------------------------------
# Index maps and what is dropped
# ------------------------------------------------------------------------------------------------

def test_ext2int_int2ext_round_trip():
    net = read_network(BASE_MATPOWER / "case300.m")  # bus numbers 1 .. 9533, not consecutive
    ids = net.case.bus[:, mp.BUS_I].astype(int)
    assert ids.max() == 9533 and len(ids) == 300
    idx = net.ext2int(ids)
    np.testing.assert_array_equal(idx, np.arange(300))
    np.testing.assert_array_equal(net.int2ext(idx), ids)
    np.testing.assert_array_equal(net.ext2int(net.int2ext(np.arange(300))), np.arange(300))
    assert net.ext2int(9533).tolist() == [299]
    # every branch end and generator bus maps back to the number written in the file
    np.testing.assert_array_equal(net.int2ext(net.f_bus), net.case.branch[net.branch_rows, mp.F_BUS])
    np.testing.assert_array_equal(net.int2ext(net.gen_bus), net.case.gen[net.gen_rows, mp.GEN_BUS])
    with pytest.raises(KeyError, match="bus 18 is not"):  # 1..17 then 19: no bus 18 in case300
        net.ext2int([1, 18])


def test_out_of_service_generator_and_branch_dropped(tmp_path):
    # gen 2 (bus 2) and branch 5 (6-7) out of service
    net = read_network(_case9_variant(tmp_path, "mpc.gen(2,8) = 0;\nmpc.branch(5,11) = 0;\n"))
    assert net.n_gen == 2 and net.gen_rows.tolist() == [0, 2]
    assert net.int2ext(net.gen_bus).tolist() == [1, 3]
    np.testing.assert_allclose(net.cost[1], [335, 100, 1225], rtol=1e-15)  # gencost row 3, not row 2
    assert net.pmax.tolist() == pytest.approx([2.5, 2.7])
    assert net.n_branch == 8 and 4 not in net.branch_rows.tolist()
    pairs = set(zip(net.int2ext(net.f_bus).tolist(), net.int2ext(net.t_bus).tolist()))
    assert (6, 7) not in pairs and (7, 8) in pairs
    assert net.n_bus == 9  # buses stay


def test_isolated_bus_dropped_with_its_branches(tmp_path):
    net = read_network(_case9_variant(tmp_path, "mpc.bus(9,2) = 4;\n"))
    assert net.n_bus == 8 and 9 not in net.bus_ids.tolist()
    assert net.n_branch == 7  # 8-9 and 9-4 go with it
    assert net.pd.sum() == pytest.approx(1.9)  # bus 9's 125 MW load is gone
    with pytest.raises(KeyError):
        net.ext2int(9)


# ------------------------------------------------------------------------------------------------
# Refused cases
# ------------------------------------------------------------------------------------------------

# case9's gencost table (lines 66-70) with generator 2 given a two-point piecewise-linear cost
# (model 1: "1 startup shutdown n x1 y1 x2 y2"); the polynomial rows padded to the same width.
PWL = ("\t2\t1500\t0\t3\t0.11\t5\t150;\n\t2\t2000\t0\t3\t0.085\t1.2\t600;\n\t2\t3000\t0\t3\t0.1225\t1\t335;\n",
       "\t2\t1500\t0\t3\t0.11\t5\t150\t0;\n\t1\t0\t0\t2\t10\t2000\t300\t9000;\n"
       "\t2\t3000\t0\t3\t0.1225\t1\t335\t0;\n")
PWL_LINE = 68


def test_piecewise_linear_cost_refused(tmp_path):
    p = _case9_variant(tmp_path, replace=PWL)
    with pytest.raises(NetworkError, match="row 2 uses piecewise-linear model 1") as exc:
        read_network(p)
    assert str(exc.value).startswith(str(p))


def test_piecewise_linear_cost_error_names_the_line(tmp_path):
    p = _case9_variant(tmp_path, replace=PWL)
    assert p.read_text().splitlines()[PWL_LINE - 1].startswith("\t1\t0\t0\t2")
    with pytest.raises(NetworkError, match=rf"^{p}:{PWL_LINE}:"):
        read_network(p)


@pytest.mark.parametrize("extra, message", [
    ("mpc.bus(1,2) = 1;\n", "no reference bus"),
    ("mpc.bus(2,1) = 1;\n", r"mpc.bus rows 1, 2: duplicate bus number BUS_I = 1"),
    ("mpc.branch(1,3) = 0;\nmpc.branch(1,4) = 0;\n", "zero impedance"),
    ("mpc.gen(1,1) = 99;\n", "refers to bus 99"),
    ("mpc.gencost = [2 0 0 2 1 0];\n", "gencost has 1 rows"),
])
def test_unmodellable_cases_refused(tmp_path, extra, message):
    with pytest.raises(NetworkError, match=message):
        read_network(_case9_variant(tmp_path, extra))


def test_missing_gencost_refused(tmp_path):
    text = CASE9.read_text().split("%%-----  OPF Data")[0]
    case = parse_case(text, tmp_path / "nocost.m")
    with pytest.raises(NetworkError, match="no mpc.gencost"):
        from_case(case)


# ------------------------------------------------------------------------------------------------
# Angle-difference limits (MATPOWER's makeAang: a limit of 0 means "no limit" on that side)
# ------------------------------------------------------------------------------------------------

def test_angle_limits_both_sides(tmp_path):
    net = read_network(_case9_variant(tmp_path, "mpc.branch(1,12) = -30;\nmpc.branch(1,13) = 45;\n"))
    assert net.has_angle_limits.tolist() == [True] + [False] * 8
    assert (net.angmin[0], net.angmax[0]) == pytest.approx((-np.pi / 6, np.pi / 4))


def test_zero_angle_limit_means_unlimited(tmp_path):
    net = read_network(_case9_variant(tmp_path, "mpc.branch(1,12) = -30;\nmpc.branch(1,13) = 0;\n"))
    assert net.angmin[0] == pytest.approx(-np.pi / 6)
    assert net.angmax[0] == np.inf


def test_fingerprint_tracks_the_problem_not_the_name(tmp_path):
    a = read_network(CASE9)
    b = read_network(_case9_variant(tmp_path, name="renamed.m"))
    c = read_network(_case9_variant(tmp_path, "mpc.bus(5,3) = 91;\n", name="other.m"))
    assert a.fingerprint() == b.fingerprint() != c.fingerprint()


# ------------------------------------------------------------------------------------------------
# Network.validate(): values no solver can model, each named by file:line, table, row and column
# (case9's lines: baseMVA 24, bus rows 29-37, gen rows 43-45, branch rows 51-59, gencost 67-69)
# ------------------------------------------------------------------------------------------------

INVALID = [
    # (id, statement(s) appended to case9 or (old, new) replacement, expected message start after "file:")
    ("nan-pd", "mpc.bus(5,3) = NaN;", r"33: mpc\.bus row 5 \(bus 5\), column PD = NaN: expected a finite number$"),
    ("inf-qd", "mpc.bus(7,4) = Inf;", r"35: mpc\.bus row 7 \(bus 7\), column QD = Inf: expected a finite number$"),
    ("nan-vm", "mpc.bus(2,8) = NaN;", r"30: mpc\.bus row 2 \(bus 2\), column VM = NaN"),
    ("vmax-below-vmin", "mpc.bus(4,12) = 0.8;",
     r"32: mpc\.bus row 4 \(bus 4\), column VMIN = 0\.9 is above VMAX = 0\.8: expected VMIN <= VMAX$"),
    ("nan-vmin", "mpc.bus(9,13) = NaN;", r"37: mpc\.bus row 9 \(bus 9\), column VMIN = NaN"),
    ("base-zero", ("mpc.baseMVA = 100;", "mpc.baseMVA = 0;"),
     r"24: mpc\.baseMVA = 0: expected a finite number > 0"),
    ("base-negative", ("mpc.baseMVA = 100;", "mpc.baseMVA = -100;"), r"24: mpc\.baseMVA = -100: expected"),
    ("base-nan", ("mpc.baseMVA = 100;", "mpc.baseMVA = NaN;"), r"24: mpc\.baseMVA = NaN: expected"),
    ("pmin-above-pmax", "mpc.gen(2,10) = 500;",
     r"44: mpc\.gen row 2 \(generator at bus 2\), column PMIN = 500 is above PMAX = 300: expected PMIN <= PMAX$"),
    ("qmin-above-qmax", "mpc.gen(3,5) = 400;",
     r"45: mpc\.gen row 3 \(generator at bus 3\), column QMIN = 400 is above QMAX = 300: expected QMIN <= QMAX$"),
    ("pmax-minus-inf", "mpc.gen(1,9) = -Inf;", r"43: mpc\.gen row 1 \(generator at bus 1\), column PMAX = -Inf: "
                                               r"expected a finite number \(or Inf: no upper limit\)$"),
    ("nan-vg", "mpc.gen(1,6) = NaN;", r"43: mpc\.gen row 1 \(generator at bus 1\), column VG = NaN"),
    ("nan-gen-status", "mpc.gen(2,8) = NaN;", r"44: mpc\.gen row 2, column GEN_STATUS = NaN: expected a finite status"),
    ("nan-r", "mpc.branch(3,3) = NaN;", r"53: mpc\.branch row 3 \(bus 5 - bus 6\), column BR_R = NaN: expected a finite"),
    ("nan-x", "mpc.branch(9,4) = NaN;", r"59: mpc\.branch row 9 \(bus 9 - bus 4\), column BR_X = NaN"),
    ("nan-rate-a", "mpc.branch(2,6) = NaN;", r"52: mpc\.branch row 2 \(bus 4 - bus 5\), column RATE_A = NaN"),
    ("nan-tap", "mpc.branch(4,9) = NaN;", r"54: mpc\.branch row 4 \(bus 3 - bus 6\), column TAP = NaN"),
    ("nan-angmin", "mpc.branch(2,12) = NaN;", r"52: mpc\.branch row 2 \(bus 4 - bus 5\), column ANGMIN = NaN"),
    ("nan-angmax", "mpc.branch(2,13) = NaN;", r"52: mpc\.branch row 2 \(bus 4 - bus 5\), column ANGMAX = NaN"),
    ("zero-impedance", "mpc.branch(5,3) = 0;\nmpc.branch(5,4) = 0;",
     r"55: mpc\.branch row 5 \(bus 6 - bus 7\), columns BR_R = BR_X = 0 \(zero impedance\): expected a non-zero"),
    ("self-loop", "mpc.branch(1,2) = 1;",
     r"51: mpc\.branch row 1 \(bus 1 - bus 1\), columns F_BUS = T_BUS = 1: expected a branch between two"),
    ("branch-to-unknown-bus", "mpc.branch(6,2) = 99;", r"56: mpc\.branch row 6, column T_BUS refers to bus 99, not in mpc\.bus: expected the number"),
    ("nan-branch-end", "mpc.branch(6,2) = NaN;", r"56: mpc\.branch row 6, column T_BUS = NaN: expected an integer"),
    ("bus-type", "mpc.bus(2,2) = 7;", r"30: mpc\.bus row 2 \(bus 2\), column BUS_TYPE = 7: expected 1 \(PQ\)"),
    ("nan-cost", "mpc.gencost(2,6) = NaN;",
     r"68: mpc\.gencost row 2 \(generator at bus 2\), column COST\+1 \(column 6\), the coefficient of pg\^1, = NaN"),
    ("nan-ncost", "mpc.gencost(3,4) = NaN;", r"69: mpc\.gencost row 3, column NCOST = NaN: expected a non-negative"),
]


@pytest.mark.parametrize("change, expected", [c[1:] for c in INVALID], ids=[c[0] for c in INVALID])
def test_invalid_values_refused_naming_file_line_row_column(tmp_path, change, expected):
    p = (_case9_variant(tmp_path, replace=change) if isinstance(change, tuple)
         else _case9_variant(tmp_path, change + "\n"))
    with pytest.raises(NetworkError) as exc:
        read_network(p)
    msg = str(exc.value)
    assert msg.startswith(f"{p}:"), msg
    assert re.match(expected, msg[len(str(p)) + 1:]), msg
    assert "\n" not in msg


def test_unlimited_bounds_may_be_infinite(tmp_path):
    net = read_network(_case9_variant(tmp_path, "mpc.gen(1,9) = Inf;\nmpc.gen(2,5) = -Inf;\n"
                                                "mpc.gen(2,4) = Inf;\nmpc.branch(2,6) = Inf;\n"))
    assert net.pmax[0] == np.inf and net.qmin[1] == -np.inf and net.qmax[1] == np.inf
    assert not net.has_flow_limits[1]


def test_every_solver_validates_its_network():
    """A network changed after it was read is checked again by each solver that takes it."""
    from acopfbench.opf.acopf import ACOPF
    from acopfbench.opf.lagrangian import PartialLagrangian
    from acopfbench.opf.powerflow import PowerFlow
    from acopfbench.certify.relaxation import SOCRelaxation

    net = read_network(CASE9)
    r = net.r.copy()
    r[2] = np.nan
    bad = dataclasses.replace(net, r=r)
    for solver in (ACOPF, PartialLagrangian, SOCRelaxation, PowerFlow):
        with pytest.raises(NetworkError, match=r"case9\.m:53: mpc\.branch row 3 \(bus 5 - bus 6\), column BR_R = "
                                               r"NaN \(in the network\): expected a finite number"):
            solver(bad)
    swapped = dataclasses.replace(net, vmin=net.vmax, vmax=net.vmin)
    with pytest.raises(NetworkError, match=r"row 1 \(bus 1\), column VMIN = 1\.1 is above VMAX = 0\.9 "
                                           r"\(per unit, in the network\)"):
        ACOPF(swapped)
    assert net.validate() is net
