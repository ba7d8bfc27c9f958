"""What a careful user tries with a network (issue 18), each probe of README's "Bad input and faults"
table in-process: a file that cannot be modelled as written is refused with one line naming the
file, line, table, row and element (an :class:`InputError`, exit status 2 in every command), and
where MATPOWER reads a value its own way (a negative RATE_A) the network is corrected and a
warning says so.  The bad files are copies of the bundled networks, written in ``tmp_path``; the
command-line side of the same probes: ``tests/test_entry_points.py``."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import pytest

from acopfbench.core.errors import InputError
from acopfbench.grid import cases
from acopfbench.grid.matpower import MatpowerParseError, read_case
from acopfbench.grid.network import read_network
from acopfbench.core.errors import NetworkError

CASES = Path(cases.__file__).resolve().parent
CASE22, CASE39 = CASES / "case22loop.m", CASES / "case39.m"


def variant(tmp_path: Path, base: Path, extra: str = "", replace: tuple[str, str] | None = None,
            name: str = "probe.m") -> Path:
    """A copy of ``base`` with ``replace`` applied and ``extra`` statements appended."""
    text = base.read_text()
    if replace:
        assert replace[0] in text
        text = text.replace(*replace)
    p = tmp_path / name
    p.write_text(text + "\n" + extra)
    return p


def line_of(path: Path, text: str) -> int:
    """The 1-based line of ``path`` that holds ``text``."""
    return next(i for i, ln in enumerate(path.read_text().splitlines(), 1) if text in ln)


def refused(path: Path, kind=InputError) -> str:
    with pytest.raises(kind) as ei:
        read_network(path)
    msg = str(ei.value)
    assert "\n" not in msg
    return msg


# ------------------------------------------------------------------------------------------------
# scalars and table shapes, after every statement
# ------------------------------------------------------------------------------------------------

def test_base_mva_as_text_is_refused_at_its_line(tmp_path):
    p = variant(tmp_path, CASE39, replace=("mpc.baseMVA = 100;", "mpc.baseMVA = 'abc';"))
    msg = refused(p, MatpowerParseError)
    assert msg.startswith(f"{p}:{line_of(p, 'baseMVA')}: mpc.baseMVA = 'abc': expected one number"), msg


def test_base_mva_as_a_table_is_refused(tmp_path):
    p = variant(tmp_path, CASE39, "mpc.baseMVA = [1 2];")
    assert "mpc.baseMVA = a 1x2 table: expected one number" in refused(p, MatpowerParseError)


def test_scalar_assigned_to_a_table_is_refused_not_listed_as_applied(tmp_path):
    p = variant(tmp_path, CASE39, "mpc.branch = 5;")
    msg = refused(p, MatpowerParseError)
    assert msg.startswith(f"{p}:{line_of(p, 'mpc.branch = 5')}: mpc.branch = 5: expected a table"), msg
    # a statement that applies is still listed
    ok = variant(tmp_path, CASE39, "mpc.bus(:,3) = 2*mpc.bus(:,3);", name="ok.m")
    assert read_case(ok).modifications == ["mpc.bus(:,3) = 2*mpc.bus(:,3)"]


def test_table_shape_is_checked_after_the_statement_that_breaks_it(tmp_path):
    p = variant(tmp_path, CASE39, "mpc.bus = [1 2 3];")
    msg = refused(p, MatpowerParseError)
    assert msg.startswith(f"{p}:{line_of(p, 'mpc.bus = [1 2 3]')}: mpc.bus has 1 row and 3 columns: "
                          f"expected at least one row and 13 columns"), msg


def test_huge_ncost_is_refused_before_any_allocation(tmp_path):
    p = variant(tmp_path, CASE39, "mpc.gencost(1,4) = 1e15;")
    t0 = time.perf_counter()
    msg = refused(p, NetworkError)
    assert time.perf_counter() - t0 < 5
    assert "mpc.gencost row 1, column NCOST = 1e+15" in msg and "expected NCOST <= 3" in msg, msg


def test_duplicate_bus_ids_are_named(tmp_path):
    p = variant(tmp_path, CASE39, "mpc.bus(5,1) = 2;")
    msg = refused(p, NetworkError)
    assert "mpc.bus rows 2, 5: duplicate bus number BUS_I = 2" in msg, msg


# ------------------------------------------------------------------------------------------------
# limit signs: MATPOWER's reading, with a warning
# ------------------------------------------------------------------------------------------------

def test_negative_rate_a_is_read_as_matpower_does_with_a_warning(tmp_path, caplog):
    from acopfbench.opf.acopf import ACOPF
    neg = variant(tmp_path, CASE22, "mpc.branch(1,6) = -50;", name="neg.m")
    pos = variant(tmp_path, CASE22, "mpc.branch(1,6) = 50;", name="pos.m")
    with caplog.at_level(logging.WARNING, logger="acopfbench"):
        net = read_network(neg)
    line = read_case(neg).row_line("branch", 0)
    expected = (f"{neg}:{line}: mpc.branch row 1 (bus 1 - bus 2), column RATE_A = -50: a negative rating, "
                f"read as MATPOWER reads it, the limit |RATE_A| = 50 MVA")
    assert net.warnings == [expected]
    assert expected in caplog.text
    assert net.rate_a[0] == pytest.approx(0.5)
    ref = read_network(pos)
    assert ref.warnings == [] and np.array_equal(net.rate_a, ref.rate_a)
    f_neg, f_pos = ACOPF(net).solve().objective, ACOPF(ref).solve().objective
    assert f_neg == pytest.approx(4540.38, abs=0.01) and f_neg == pytest.approx(f_pos, rel=1e-9)


# ------------------------------------------------------------------------------------------------
# islands
# ------------------------------------------------------------------------------------------------

def test_island_without_reference_bus_is_refused(tmp_path):
    p = variant(tmp_path, CASE22, "mpc.branch([11 22],11) = 0;")  # buses 12..22 cut off from bus 1
    msg = refused(p, NetworkError)
    assert "mpc.bus: buses 12, 13, 14, 15, 16, 17, 18, 19 ... (11 of 22) form an island" in msg, msg
    assert "no reference bus (type 3)" in msg


def test_island_with_load_and_no_generator_is_refused(tmp_path):
    p = variant(tmp_path, CASE22, "mpc.branch([11 12],11) = 0;")  # bus 12 (load, no generator) alone
    msg = refused(p, NetworkError)
    assert "mpc.bus: bus 12 (1 of 22) is an island" in msg, msg
    assert "load (or a shunt) and no in-service generator" in msg, msg


def test_island_with_its_own_reference_and_generator_is_accepted(tmp_path):
    p = variant(tmp_path, CASE22, "mpc.branch([11 22],11) = 0;\nmpc.bus(13,2) = 3;")  # bus 13 has a generator
    net = read_network(p)
    assert len(net.ref) == 2


# ------------------------------------------------------------------------------------------------
# case resolution: a file that exists is the user's
# ------------------------------------------------------------------------------------------------

def test_users_file_wins_over_the_bundled_name(tmp_path, monkeypatch, caplog):
    monkeypatch.chdir(tmp_path)
    own = variant(tmp_path, CASE22, "mpc.bus(:,3) = 2*mpc.bus(:,3);", name="case22loop.m")
    with caplog.at_level(logging.INFO, logger="acopfbench"):
        net = cases.load_case("case22loop.m")
    assert Path(net.source).resolve() == own.resolve()
    assert net.pd.sum() == pytest.approx(2 * cases.load_case("22").pd.sum())
    assert f"the file {own.resolve()}" in caplog.text


def test_bundled_name_used_only_where_no_such_file_exists(tmp_path, monkeypatch, caplog):
    monkeypatch.chdir(tmp_path)
    with caplog.at_level(logging.INFO, logger="acopfbench"):
        net = cases.load_case("case22loop.m")
    assert Path(net.source) == CASE22 and net.name == "case22loop"
    assert "the bundled network case22loop" in caplog.text
    with pytest.raises(cases.UnknownCaseError, match="does not exist"):
        cases.resolve("./case22loop.m")  # a path names a file, never the bundled network
