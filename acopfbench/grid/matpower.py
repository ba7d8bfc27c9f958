"""Reader and writer for MATPOWER version-2 case files (``.m``), without evaluating arbitrary text.

A case file is a MATLAB function that fills a struct ``mpc``.  This module understands the subset of
MATLAB that case files in the wild use, and nothing else:

* ``function mpc = name``
* ``mpc.FIELD = scalar;`` and ``mpc.FIELD = 'text';``
* ``mpc.FIELD = [ ... ];`` numeric tables, rows split by ``;`` or new lines, entries by blanks or
  commas; each entry may be plain arithmetic (``15*4``, ``-5*4``, ``0.01*0``, ``Inf``)
* ``mpc.FIELD = { ... };`` cell arrays of strings (``bus_name``, ``genfuel``) kept as text
* assignments into tables that follow them, e.g. ``mpc.bus(:,3) = 2.15*mpc.bus(:,3);``,
  ``mpc.bus(:,12) = 1.05;`` or ``mpc.bus(mpc.bus(:,3)<0,[3,4]) = 0;``: an expression language of
  numbers, ``+ - * / ^`` (and their element-wise forms), comparisons, parentheses, ``[a, b]`` index
  lists, ``:`` and references ``mpc.TABLE(rows, cols)``, evaluated on numpy arrays by
  :mod:`acopfbench.grid.matexpr`.

Anything else raises :class:`MatpowerParseError` naming the file, the line and what was expected:
a statement is never skipped silently, because a reader that drops the statements after the tables
gets the wrong 22- and 118-bus networks of Bukhsh et al.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from acopfbench.core.errors import InputError
from acopfbench.grid.matexpr import ExprError, Parser, clip, evaluate
from acopfbench.grid import fields
from acopfbench.grid.fields import REQUIRED_TABLES

# MATPOWER column indices (0-based), named as in MATPOWER's idx_bus / idx_gen / idx_brch / idx_cost.
BUS_I, BUS_TYPE, PD, QD, GS, BS, BUS_AREA, VM, VA, BASE_KV, ZONE, VMAX, VMIN = range(13)
GEN_BUS, PG, QG, QMAX, QMIN, VG, MBASE, GEN_STATUS, PMAX, PMIN = range(10)
F_BUS, T_BUS, BR_R, BR_X, BR_B, RATE_A, RATE_B, RATE_C, TAP, SHIFT, BR_STATUS, ANGMIN, ANGMAX = range(13)
MODEL, STARTUP, SHUTDOWN, NCOST, COST = range(5)
PW_LINEAR, POLYNOMIAL = 1, 2
PQ, PV, REF, NONE = 1, 2, 3, 4

# Bus-table columns appended by MATPOWER's OPF (in result files): LAM_P, LAM_Q, MU_VMAX, MU_VMIN.
LAM_P, LAM_Q, MU_VMAX, MU_VMIN = 13, 14, 15, 16

#: MATPOWER's name of each column (idx_bus, idx_gen, idx_brch, idx_cost), by table and index, for
#: error messages; gencost columns from COST on are the coefficients.
COLUMN_NAMES: dict[str, dict[int, str]] = {
    "bus": dict(enumerate("BUS_I BUS_TYPE PD QD GS BS BUS_AREA VM VA BASE_KV ZONE VMAX VMIN".split())),
    "gen": dict(enumerate("GEN_BUS PG QG QMAX QMIN VG MBASE GEN_STATUS PMAX PMIN".split())),
    "branch": dict(enumerate("F_BUS T_BUS BR_R BR_X BR_B RATE_A RATE_B RATE_C TAP SHIFT BR_STATUS ANGMIN ANGMAX".split())),
    "gencost": dict(enumerate("MODEL STARTUP SHUTDOWN NCOST".split())),
}


def column_name(table: str, col: int) -> str:
    """MATPOWER's name of column ``col`` (0-based) of ``table``, e.g. ``VMAX``; ``COST+k`` for the
    k-th cost coefficient and the 1-based column number where MATPOWER has no name."""
    name = COLUMN_NAMES.get(table, {}).get(col)
    if name is None and table == "gencost" and col >= COST:
        name = f"COST+{col - COST}" if col > COST else "COST"
    return name or f"column {col + 1}"

class MatpowerParseError(InputError):
    """A case file that cannot be read; the message starts with ``file:line:``."""

    def __init__(self, path: str | Path, line: int, message: str):
        self.path, self.line = str(path), line
        super().__init__(f"{path}:{line}: {message}")


@dataclass
class MatpowerCase:
    """The ``mpc`` struct of a case file, with every modification statement applied.

    Tables are float arrays in MATPOWER's own units (MW, MVAr, degrees, p.u. voltages).
    """

    name: str
    path: str
    base_mva: float
    tables: dict[str, np.ndarray]
    text_fields: dict[str, object] = field(default_factory=dict)
    modifications: list[str] = field(default_factory=list)
    row_lines: dict[str, list[int]] = field(default_factory=dict, repr=False)  # file line of each table row
    field_lines: dict[str, int] = field(default_factory=dict, repr=False)  # file line of each scalar field

    def row_line(self, table: str, row: int) -> int:
        """File line (1-based) of row ``row`` (0-based) of ``table``; 0 when unknown."""
        lines = self.row_lines.get(table, [])
        return lines[row] if 0 <= row < len(lines) else 0

    @property
    def bus(self) -> np.ndarray:
        return self.tables["bus"]

    @property
    def gen(self) -> np.ndarray:
        return self.tables["gen"]

    @property
    def branch(self) -> np.ndarray:
        return self.tables["branch"]

    @property
    def gencost(self) -> np.ndarray | None:
        return self.tables.get("gencost")


# --------------------------------------------------------------------------------------------
# Statement reader
# --------------------------------------------------------------------------------------------

_FUNCTION = re.compile(r"^function\s+(?:\w+\s*=\s*)?(?P<name>\w+)\s*$")
_OPEN_BLOCK = re.compile(r"^mpc\.(?P<field>\w+)\s*=\s*(?P<open>[\[{])(?P<rest>.*)$")
_SIMPLE = re.compile(r"^mpc\.(?P<field>\w+)\s*=\s*(?P<rhs>.+?)\s*;?\s*$")
_INDEXED = re.compile(r"^(?P<lhs>mpc\.\w+\s*\(.*?\))\s*=\s*(?P<rhs>[^=].*?)\s*;?\s*$")
_STRING = re.compile(r"^'(?P<s>[^']*)'$")


def _strip_comment(line: str) -> str:
    """Drop a ``%`` comment, ignoring ``%`` inside single-quoted strings."""
    in_str = False
    for i, ch in enumerate(line):
        if ch == "'":
            in_str = not in_str
        elif ch == "%" and not in_str:
            return line[:i]
    return line


def _split_statements(line: str) -> list[str]:
    """Split a line at top-level ``;`` (outside brackets, parentheses and strings)."""
    parts, depth, in_str, start = [], 0, False, 0
    for i, ch in enumerate(line):
        if ch == "'":
            in_str = not in_str
        elif in_str:
            continue
        elif ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth -= 1
        elif ch == ";" and depth == 0:
            parts.append(line[start:i])
            start = i + 1
    parts.append(line[start:])
    return [p.strip() for p in parts if p.strip()]


def _parse_table(path, rows_text: list[tuple[int, str]]) -> tuple[np.ndarray, list[int]]:
    rows: list[list[float]] = []
    row_lines: list[int] = []
    for lineno, text in rows_text:
        for chunk in text.split(";"):
            entries = [e for e in re.split(r"[\s,]+", chunk.strip()) if e]
            if not entries:
                continue
            try:
                rows.append([float(evaluate(e)) for e in entries])
            except ExprError as exc:
                raise MatpowerParseError(path, lineno, f"table entry: {exc}") from None
            row_lines.append(lineno)
    if not rows:
        return np.zeros((0, 0)), []
    width = len(rows[0])
    for r, ln in zip(rows, row_lines):
        if len(r) != width:
            raise MatpowerParseError(path, ln, f"row has {len(r)} entries, expected {width} like the first row")
    return np.array(rows, dtype=float), row_lines


def _parse_cell(block_text: str) -> list[str]:
    return re.findall(r"'([^']*)'", block_text)


def read_case(path: str | Path) -> MatpowerCase:
    """Read a MATPOWER version-2 case file and apply the assignments that follow its tables."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise MatpowerParseError(path, 0, f"cannot read file: {exc.strerror}") from None
    try:
        text = data.decode("utf-8-sig")  # a byte-order mark (as Windows editors write) is no content
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise MatpowerParseError(
            path, line, f"invalid UTF-8 at byte offset {exc.start} (byte 0x{data[exc.start]:02x}); "
                        f"expected a UTF-8 (or ASCII) MATPOWER text file") from None
    return parse_case(text, path)


def parse_case(text: str, path: str | Path = "<string>") -> MatpowerCase:
    """Parse the text of a MATPOWER version-2 case file (``path`` names it in errors)."""
    lines = text.splitlines()
    name = Path(str(path)).stem
    tables: dict[str, np.ndarray] = {}
    row_lines: dict[str, list[int]] = {}
    text_fields: dict[str, object] = {}
    field_lines: dict[str, int] = {}
    modifications: list[str] = []
    base_mva = None
    version_seen = False
    i = 0
    while i < len(lines):
        lineno = i + 1
        line = _strip_comment(lines[i]).strip()
        i += 1
        if not line:
            continue
        m = _FUNCTION.match(line)
        if m:
            name = m.group("name")
            continue
        if line in ("end", "return", "end;", "return;"):
            continue
        m = _OPEN_BLOCK.match(line)
        if m:
            fld, opener = m.group("field"), m.group("open")
            body, i = _read_block(lines, i, lineno, m.group("rest"), fld, "]" if opener == "[" else "}", path)
            if opener == "[":
                table, lines_of_rows = _parse_table(path, body)
                _refuse(path, lineno, fields.check_value(fld, table))
                if fld in fields.SCALAR_FIELDS:
                    text_fields[fld] = fields.as_scalar(table)
                else:
                    tables[fld], row_lines[fld] = table, lines_of_rows
                    _refuse(path, lineno, fields.check_shapes(tables))
            else:
                text_fields[fld] = _parse_cell("\n".join(t for _, t in body))
                _refuse(path, lineno, fields.check_value(fld, "{...}"))
        else:
            for stmt in _split_statements(line):
                _apply_statement(stmt, path, lineno, tables, text_fields, modifications)
                _refuse(path, lineno, fields.check_shapes(tables), f"after {clip(stmt)}, ")
                if stmt.startswith("mpc.version"):
                    version_seen = True
        if "baseMVA" in text_fields:
            base_mva = text_fields.pop("baseMVA")
            field_lines["baseMVA"] = lineno
    _check_case(path, tables, text_fields.get("version"), version_seen, base_mva)
    return MatpowerCase(name=name, path=str(path), base_mva=float(base_mva), tables=tables,
                        text_fields=text_fields, modifications=modifications, row_lines=row_lines,
                        field_lines=field_lines)


def _refuse(path, lineno: int, problem: str | None, prefix: str = "") -> None:
    """Raise :class:`MatpowerParseError` at ``path:lineno`` when a field check found ``problem``."""
    if problem:
        raise MatpowerParseError(path, lineno, prefix + problem)


def _read_block(lines: list[str], i: int, lineno: int, rest: str, fld: str, closer: str,
                path) -> tuple[list[tuple[int, str]], int]:
    """The body of the block ``mpc.FLD = [`` (or ``{``) opened at line ``lineno``, whose text
    after the opener is ``rest``, up to its ``closer``: ((line, text) per line, index of the next
    line).  A block that runs into the next ``mpc.`` statement or the end of file is refused."""
    body: list[tuple[int, str]] = []
    start_line = lineno
    while True:
        if closer in rest:
            before, after = rest.split(closer, 1)
            body.append((lineno, before))
            if after.strip() not in ("", ";"):
                raise MatpowerParseError(path, lineno, f"unexpected text {clip(after)} after '{closer}'")
            return body, i
        body.append((lineno, rest))
        if i >= len(lines):
            raise MatpowerParseError(path, start_line, f"mpc.{fld}: no closing '{closer}' before end of file")
        lineno = i + 1
        rest = _strip_comment(lines[i])
        i += 1
        if re.match(r"^\s*mpc\.\w+", rest):
            raise MatpowerParseError(
                path, start_line, f"mpc.{fld} opened at line {start_line} has no closing '{closer}' "
                                  f"before the statement at line {lineno}")


def _check_case(path, tables: dict[str, np.ndarray], version, version_seen: bool, base_mva) -> None:
    """The format version (2, where given), ``baseMVA`` and the required tables (their shapes were
    checked after each statement)."""
    if version_seen and str(version) != "2":
        raise MatpowerParseError(path, 0, f"MATPOWER case format version {version!r} is not supported (expected '2')")
    if base_mva is None:
        raise MatpowerParseError(path, 0, "no mpc.baseMVA found (expected 'mpc.baseMVA = 100;')")
    for tab in REQUIRED_TABLES:
        if tab not in tables:
            raise MatpowerParseError(path, 0, f"no mpc.{tab} table found (expected 'mpc.{tab} = [ ... ];')")


def _apply_statement(stmt, path, lineno, tables, text_fields, modifications):
    m = _INDEXED.match(stmt)
    if m and "(" in m.group("lhs"):
        try:
            p = Parser(m.group("lhs"), tables)
            fld, rows, cols = p.target()
            if not p.at_end():
                raise ExprError(f"unexpected {p.peek()[1]!r} on the left-hand side")
            table = p.table(fld)
            value = evaluate(m.group("rhs"), tables)
            r = p.index(rows, table.shape[0])
            c = p.index(cols, table.shape[1])
            table[np.ix_(r, c)] = np.broadcast_to(np.reshape(value, (-1, 1)) if np.ndim(value) == 1 and len(c) == 1
                                                  else value, (len(r), len(c)))
        except (ExprError, ValueError) as exc:
            raise MatpowerParseError(
                path, lineno,
                f"cannot apply {clip(stmt)}: {exc} (expected an assignment like 'mpc.bus(:,3) = 2.15*mpc.bus(:,3);')",
            ) from None
        modifications.append(stmt)
        return
    m = _SIMPLE.match(stmt)
    if m:
        fld, rhs = m.group("field"), m.group("rhs")
        sm = _STRING.match(rhs)
        if sm:
            _refuse(path, lineno, fields.check_value(fld, sm.group("s")))
            text_fields[fld] = sm.group("s")
            return
        try:
            value = evaluate(rhs, tables)
        except ExprError as exc:
            raise MatpowerParseError(path, lineno, f"cannot evaluate {clip(stmt)}: {exc}") from None
        _refuse(path, lineno, fields.check_value(fld, value))
        if fld in fields.SCALAR_FIELDS:
            text_fields[fld] = fields.as_scalar(value)
        elif np.ndim(value) == 0:
            text_fields[fld] = float(value)
        else:
            tables[fld] = np.atleast_2d(np.asarray(value, dtype=float))
        if fld in tables:
            modifications.append(stmt)
        return
    raise MatpowerParseError(
        path, lineno,
        f"cannot interpret {clip(stmt)} (expected 'mpc.FIELD = value;', a table 'mpc.FIELD = [...]' or an "
        f"assignment like 'mpc.bus(:,3) = 2.15*mpc.bus(:,3);')",
    )


# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------

_HEADERS = {
    "bus": "bus_i type Pd Qd Gs Bs area Vm Va baseKV zone Vmax Vmin",
    "gen": "bus Pg Qg Qmax Qmin Vg mBase status Pmax Pmin ...",
    "branch": "fbus tbus r x b rateA rateB rateC ratio angle status angmin angmax",
    "gencost": "2 startup shutdown n c(n-1) ... c0",
}


def _fmt(v: float) -> str:
    if np.isinf(v):
        return "Inf" if v > 0 else "-Inf"
    if float(v).is_integer() and abs(v) < 1e15:
        return str(int(v))
    return repr(float(v))


def write_case(case: MatpowerCase, path: str | Path, header: str) -> None:
    """Write ``case`` as a MATPOWER version-2 file; ``header`` (source, modification) becomes comments."""
    out = [f"function mpc = {Path(path).stem}"]
    out += ["%" + (" " + ln if ln else "") for ln in header.strip().splitlines()]
    out += ["", "%% MATPOWER Case Format : Version 2", "mpc.version = '2';", f"mpc.baseMVA = {_fmt(case.base_mva)};"]
    for tab in ("bus", "gen", "branch", "gencost"):
        if tab not in case.tables:
            continue
        out += ["", f"%% {tab} data", f"%\t{_HEADERS[tab]}", f"mpc.{tab} = ["]
        out += ["\t" + "\t".join(_fmt(v) for v in row) + ";" for row in case.tables[tab]]
        out.append("];")
    out.append("")
    Path(path).write_text("\n".join(out))
