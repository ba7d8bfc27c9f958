"""The MATPOWER reader: modification statements applied, arithmetic entries, malformed files refused
with ``file:line`` messages, nothing executed, and the writer's round trip.

Expected values are computed by hand from the text of the files (line numbers and entries quoted)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from acopfbench.grid import matexpr
from acopfbench.grid import matpower as mp
from acopfbench.grid.matpower import MatpowerParseError, parse_case, read_case, write_case

from tests.conftest import BASE_MATPOWER, BUKHSH, requires_cases

# A two-bus case in the format of MATPOWER's case9 (line numbers matter for the error tests).
TINY = """\
function mpc = tiny
mpc.version = '2';
mpc.baseMVA = 100;
mpc.bus = [
\t1\t3\t0\t0\t0\t0\t1\t1\t0\t345\t1\t1.1\t0.9;
\t2\t1\t90\t30\t0\t0\t1\t1\t0\t345\t1\t1.1\t0.9;
];
mpc.gen = [
\t1\t0\t0\t300\t-300\t1\t100\t1\t250\t10\t0\t0\t0\t0\t0\t0\t0\t0\t0\t0\t0;
];
mpc.branch = [
\t1\t2\t0.01\t0.085\t0.176\t250\t250\t250\t0\t0\t1\t-360\t360;
];
mpc.gencost = [
\t2\t1500\t0\t3\t0.11\t5\t150;
];
"""
TINY_LINES = len(TINY.splitlines())  # 16


def _write(tmp_path, text: str, name: str = "bad.m"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _assert_at(exc: pytest.ExceptionInfo, path, line: int):
    msg = str(exc.value)
    assert msg.startswith(f"{path}:{line}:"), msg
    assert exc.value.line == line


# ------------------------------------------------------------------------------------------------
# Modification statements of the Bukhsh files
# ------------------------------------------------------------------------------------------------

@requires_cases
def test_case22loop_loads_scaled_by_2_15():
    # lines 93-94: mpc.bus(:,3)=2.15*mpc.bus(:,3);  mpc.bus(:,4)=2.15*mpc.bus(:,4)   (no ';')
    c = read_case(BUKHSH / "case22loop.m")
    assert c.bus[1, mp.PD] == pytest.approx(95 * 2.15, rel=1e-15)  # bus 2: "2 1 95 20 ..."
    assert c.bus[1, mp.QD] == pytest.approx(20 * 2.15, rel=1e-15)
    even = c.bus[:, mp.BUS_I] % 2 == 0  # load buses 2, 4, ..., 22 carry 95 MW, 20 MVAr
    np.testing.assert_allclose(c.bus[even, mp.PD], 204.25, rtol=1e-15)
    np.testing.assert_allclose(c.bus[even, mp.QD], 43.0, rtol=1e-15)
    np.testing.assert_array_equal(c.bus[~even, mp.PD], 0.0)
    assert c.gen.shape == (11, 21) and c.branch.shape == (22, 13)
    assert len(c.modifications) == 2


@requires_cases
def test_case118mod_generation_bounds_times_7():
    # lines 453-455: mpc.gen(:,4|5|9) = 7*mpc.gen(:,4|5|9); first gen row (line 143):
    # "1 0 0 15 -5 0.955 100 1 100 0 ..."
    c = read_case(BUKHSH / "case118mod.m")
    np.testing.assert_allclose(c.gen[0, [mp.QMAX, mp.QMIN, mp.PMAX]], [15 * 7, -5 * 7, 100 * 7], rtol=1e-15)
    # second row (line 144): "4 0 0 300 -300 0.998 100 1 100"
    np.testing.assert_allclose(c.gen[1, [mp.QMAX, mp.QMIN, mp.PMAX]], [2100, -2100, 700], rtol=1e-15)
    # every other column untouched: the gen table is the standard case118's, line for line
    base = read_case(BASE_MATPOWER / "case118.m")
    scaled = [mp.QMAX, mp.QMIN, mp.PMAX]
    np.testing.assert_allclose(c.gen[:, scaled], 7 * base.gen[:, scaled], rtol=1e-15)
    other = np.setdiff1d(np.arange(c.gen.shape[1]), scaled)
    np.testing.assert_array_equal(c.gen[:, other], base.gen[:, other])
    np.testing.assert_array_equal(c.bus, base.bus)


@requires_cases
def test_case300mod_scaling_then_logical_index_assignment():
    # line 892: mpc.gen(:,5) = -5;  lines 894-895: loads x0.60;
    # line 897: mpc.bus(mpc.bus(:,3)<0,[3,4]) = 0;   (applied after the scaling)
    c = read_case(BUKHSH / "case300mod.m")
    np.testing.assert_array_equal(c.gen[:, mp.QMIN], -5.0)
    bus = {int(b): row for b, row in zip(c.bus[:, mp.BUS_I], c.bus)}
    assert bus[1][[mp.PD, mp.QD]] == pytest.approx([90 * 0.6, 49 * 0.6], rel=1e-15)        # line 20
    assert bus[9533][[mp.PD, mp.QD]] == pytest.approx([1.19 * 0.6, 0.41 * 0.6], rel=1e-15)  # line 319
    # negative loads in the file (bus Pd < 0): both Pd and Qd zeroed, whatever the sign of Qd
    for b in (51, 207, 250, 281, 323, 552, 664, 1200):  # e.g. line 63 "51 1 -5 5 ...", line 253 "323 1 -14.9 26.5"
        np.testing.assert_array_equal(bus[b][[mp.PD, mp.QD]], [0.0, 0.0])
    assert np.all(c.bus[:, mp.PD] >= 0)
    base = read_case(BASE_MATPOWER / "case300.m")  # same bus table before the modifications
    pd, qd = 0.6 * base.bus[:, mp.PD], 0.6 * base.bus[:, mp.QD]
    neg = pd < 0
    assert neg.sum() == 8
    np.testing.assert_allclose(c.bus[:, mp.PD], np.where(neg, 0.0, pd), rtol=1e-15)
    np.testing.assert_allclose(c.bus[:, mp.QD], np.where(neg, 0.0, qd), rtol=1e-15)
    assert len(c.modifications) == 4


@requires_cases
def test_arithmetic_entries_case39mod3_case118mod1():
    c = read_case(BUKHSH / "case39mod3.m")
    # line 64: "30 250 161.762 400*4 140*4 1.0499 100 1 1040*4 ..."
    np.testing.assert_allclose(c.gen[0, [mp.PG, mp.QG, mp.QMAX, mp.QMIN, mp.PMAX]],
                               [250, 161.762, 1600, 560, 4160], rtol=1e-15)
    # line 65: "31 677.871 221.574 300*4 -100*4 0.982 100 1 646*4"
    np.testing.assert_allclose(c.gen[1, [mp.QMAX, mp.QMIN, mp.PMAX]], [1200, -400, 2584], rtol=1e-15)
    # line 132: gencost "2 0 0 3 0.01*0 0.3 0.2*0"
    np.testing.assert_allclose(c.gencost[0], [2, 0, 0, 3, 0, 0.3, 0], rtol=0, atol=0)
    c = read_case(BUKHSH / "case118mod1.m")
    # line 143: "1 0 0 15*4 -5*4 0.955 100 1 100*4"
    np.testing.assert_allclose(c.gen[0, [mp.QMAX, mp.QMIN, mp.PMAX]], [60, -20, 400], rtol=1e-15)
    # line 147: "10 450 0 200*4 -147*4 1.05 100 1 550*4"
    np.testing.assert_allclose(c.gen[4, [mp.PG, mp.QMAX, mp.QMIN, mp.PMAX]], [450, 800, -588, 2200], rtol=1e-15)


def test_expression_subset():
    t = {"bus": np.array([[1.0, -2.0], [3.0, 4.0]])}
    assert matexpr.evaluate("-5*4") == -20
    assert matexpr.evaluate("2^3 - 1") == 7
    assert matexpr.evaluate("Inf") == np.inf
    np.testing.assert_array_equal(matexpr.evaluate("mpc.bus(:,2) < 0", t), [True, False])
    np.testing.assert_array_equal(matexpr.evaluate("2.*mpc.bus(:,1)", t), [2.0, 6.0])


def test_assignments_broadcast_and_select():
    text = TINY + "mpc.bus(:,12) = 1.05;\nmpc.bus(2,[3,4]) = [10, 20];\nmpc.gen(mpc.gen(:,9)>100,10) = 0;\n"
    c = parse_case(text, "mem.m")
    np.testing.assert_array_equal(c.bus[:, mp.VMAX], [1.05, 1.05])
    np.testing.assert_array_equal(c.bus[1, [mp.PD, mp.QD]], [10, 20])
    assert c.gen[0, mp.PMIN] == 0
    assert len(c.modifications) == 3


# ------------------------------------------------------------------------------------------------
# Malformed input: refused, with file:line
# ------------------------------------------------------------------------------------------------

def test_unknown_statement(tmp_path):
    p = _write(tmp_path, TINY + "mpc.foo = bar(3);\n")
    with pytest.raises(MatpowerParseError, match="unknown name 'bar'") as exc:
        read_case(p)
    _assert_at(exc, p, TINY_LINES + 1)


@pytest.mark.parametrize("line", ["system('rm -rf /tmp/acopfbench_should_not_exist');",
                                  "!rm -rf /tmp/acopfbench_should_not_exist",
                                  "eval('mpc.baseMVA = 1');",
                                  "x = 3;"])
def test_non_mpc_statements_are_refused_not_run(tmp_path, line):
    p = _write(tmp_path, TINY + line + "\n")
    with pytest.raises(MatpowerParseError, match="cannot interpret") as exc:
        read_case(p)
    _assert_at(exc, p, TINY_LINES + 1)


def test_row_of_wrong_length(tmp_path):
    p = _write(tmp_path, TINY.replace("\t1.1\t0.9;\n];", "\t1.1;\n];"))  # bus row 2 (line 6): 12 entries
    with pytest.raises(MatpowerParseError, match="row has 12 entries, expected 13") as exc:
        read_case(p)
    _assert_at(exc, p, 6)


def test_bad_table_entry(tmp_path):
    p = _write(tmp_path, TINY.replace("0.176", "0.1x76"))  # branch row, line 12
    with pytest.raises(MatpowerParseError, match="table entry") as exc:
        read_case(p)
    _assert_at(exc, p, 12)


def test_unclosed_table_at_end_of_file(tmp_path):
    p = _write(tmp_path, TINY.rsplit("];", 1)[0])  # gencost opened at line 14, never closed
    with pytest.raises(MatpowerParseError, match="no closing") as exc:
        read_case(p)
    _assert_at(exc, p, 14)


def test_unclosed_table_before_next_table(tmp_path):
    # bus table (line 4) never closed: the reader stops at the next 'mpc.gen = [' line (7 after the
    # deletion), which cannot be a row, and names the unclosed table and both lines.
    p = _write(tmp_path, TINY.replace("];\nmpc.gen", "mpc.gen", 1))
    with pytest.raises(MatpowerParseError, match=r"mpc\.bus opened at line 4 has no closing '\]'.*line 7") as exc:
        read_case(p)
    _assert_at(exc, p, 4)


def test_missing_bus_table(tmp_path):
    text = TINY.split("mpc.bus = [")[0] + "mpc.gen = [" + TINY.split("mpc.gen = [")[1]
    p = _write(tmp_path, text)
    with pytest.raises(MatpowerParseError, match=r"no mpc\.bus table") as exc:
        read_case(p)
    assert re.match(rf"{re.escape(str(p))}:\d+:", str(exc.value))


def test_missing_base_mva_and_wrong_version(tmp_path):
    with pytest.raises(MatpowerParseError, match="baseMVA"):
        read_case(_write(tmp_path, TINY.replace("mpc.baseMVA = 100;\n", "")))
    with pytest.raises(MatpowerParseError, match="version"):
        read_case(_write(tmp_path, TINY.replace("mpc.version = '2';", "mpc.version = '1';"), "v1.m"))


def test_bad_index_in_assignment(tmp_path):
    p = _write(tmp_path, TINY + "mpc.bus(:,14) = 1;\n")
    with pytest.raises(MatpowerParseError, match="out of range") as exc:
        read_case(p)
    _assert_at(exc, p, TINY_LINES + 1)


def test_missing_file(tmp_path):
    with pytest.raises(MatpowerParseError, match="cannot read file"):
        read_case(tmp_path / "nope.m")


def test_invalid_utf8_names_byte_offset(tmp_path):
    data = TINY.encode()
    offset = data.index(b"mpc.gen")  # start of line 8
    p = tmp_path / "latin.m"
    p.write_bytes(data[:offset] + b"% caf\xe9\n" + data[offset:])
    with pytest.raises(MatpowerParseError, match=rf"invalid UTF-8 at byte offset {offset + 5} \(byte 0xe9\)") as exc:
        read_case(p)
    _assert_at(exc, p, 8)


def test_utf8_byte_order_mark_is_read(tmp_path):
    """A UTF-8 byte-order mark (as Windows editors write it) is not content: the file reads as without it."""
    p = tmp_path / "bom.m"
    p.write_bytes(b"\xef\xbb\xbf" + TINY.encode())
    assert read_case(p).bus.shape == (2, 13)


def test_utf8_comment_is_read(tmp_path):
    p = tmp_path / "utf8.m"
    p.write_bytes(TINY.replace("function mpc = tiny\n", "function mpc = tiny\n% caf\u00e9 \u2013 ok\n").encode("utf-8"))
    assert read_case(p).bus.shape == (2, 13)


@pytest.mark.parametrize("stmt, where", [
    ("mpc.baseMVA = " + "(" * 5000 + "100" + ")" * 5000 + ";", "cannot evaluate"),
    ("mpc.bus(2,3) = " + "(" * 5000 + "1" + ")" * 5000 + ";", "cannot apply"),
    ("mpc.extra = [" + "(" * 5000 + "1" + ")" * 5000 + "];", "table entry"),
    ("mpc.baseMVA = " + "-" * 5000 + "100;", "cannot evaluate"),
    ("mpc.bus(2,3) = " + "[" * 5000 + "1" + "]" * 5000 + ";", "cannot apply"),
], ids=["parentheses", "assignment", "table-entry", "unary-minus", "brackets"])
def test_deep_nesting_is_a_parse_error_not_recursion(tmp_path, stmt, where):
    p = _write(tmp_path, TINY + stmt + "\n")
    with pytest.raises(MatpowerParseError, match=f"{where}.*nested deeper than {matexpr.MAX_NESTING} levels") as exc:
        read_case(p)
    _assert_at(exc, p, TINY_LINES + 1)
    assert len(str(exc.value)) - len(str(p)) < 400  # the 10000-character expression is shortened


def test_nesting_up_to_the_limit_evaluates():
    depth = matexpr.MAX_NESTING
    assert matexpr.evaluate("(" * depth + "2" + ")" * depth) == 2
    assert matexpr.evaluate("-" * depth + "3") == (-3 if depth % 2 else 3)
    with pytest.raises(ValueError, match="nested deeper"):
        matexpr.evaluate("(" * (depth + 1) + "2" + ")" * (depth + 1))


# ------------------------------------------------------------------------------------------------
# Writer
# ------------------------------------------------------------------------------------------------

@requires_cases
@pytest.mark.parametrize("name", ["case300mod", "case39mod3", "case22loop"])
def test_write_read_round_trip(tmp_path, name):
    c = read_case(BUKHSH / f"{name}.m")
    out = tmp_path / f"{name}_copy.m"
    write_case(c, out, header=f"copy of {name}\nmodifications applied")
    c2 = read_case(out)
    assert c2.base_mva == c.base_mva and not c2.modifications
    for tab in ("bus", "gen", "branch", "gencost"):
        np.testing.assert_array_equal(c2.tables[tab], c.tables[tab])
