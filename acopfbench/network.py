"""The network in per-unit arrays: buses, generators, branches, costs, admittances and index maps.

Everything inside is per unit on ``base_mva`` and radians; MW, MVAr and degrees appear only where
data enters (:func:`from_case`) or leaves (:meth:`Network.to_case`).  Out-of-service generators and
branches and isolated buses (type 4) are dropped; the external-to-internal bus map is kept
(``bus_ids[i]`` is the external number of internal bus ``i``; :meth:`Network.ext2int` inverts it),
as are the rows of the file that each generator and branch came from.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from . import matpower as mp
from .errors import InputError
from .matpower import MatpowerCase, MatpowerParseError, read_case  # noqa: F401  (re-exported)


class NetworkError(InputError):
    """A case that parses but cannot be modelled (e.g. unsupported cost model, no reference bus)."""


@dataclass
class Network:
    """Per-unit network data, indices internal (0-based, consecutive)."""

    name: str
    source: str
    base_mva: float
    # buses (n_bus)
    bus_ids: np.ndarray
    bus_rows: np.ndarray  # row of each bus in the file's bus table
    bus_type: np.ndarray
    pd: np.ndarray
    qd: np.ndarray
    gs: np.ndarray
    bs: np.ndarray
    vmin: np.ndarray
    vmax: np.ndarray
    vm0: np.ndarray
    va0: np.ndarray
    ref: np.ndarray  # internal indices of reference buses
    # generators (n_gen)
    gen_bus: np.ndarray
    gen_rows: np.ndarray  # row of each generator in the file's gen table
    pmin: np.ndarray
    pmax: np.ndarray
    qmin: np.ndarray
    qmax: np.ndarray
    vg: np.ndarray
    pg0: np.ndarray
    qg0: np.ndarray
    cost: np.ndarray  # (n_gen, degree+1), ascending powers of pg in p.u., $/h
    # branches (n_branch)
    f_bus: np.ndarray
    t_bus: np.ndarray
    branch_rows: np.ndarray
    r: np.ndarray
    x: np.ndarray
    b: np.ndarray
    rate_a: np.ndarray  # p.u., inf where the file has 0 (unlimited)
    tap: np.ndarray  # off-nominal ratio (1 where the file has 0)
    shift: np.ndarray  # rad
    angmin: np.ndarray  # rad, -inf where the file has <= -360 degrees
    angmax: np.ndarray  # rad, +inf where the file has >= 360 degrees
    case: MatpowerCase | None = field(default=None, repr=False)

    # sizes ------------------------------------------------------------------------------------
    @property
    def n_bus(self) -> int:
        return len(self.bus_ids)

    @property
    def n_gen(self) -> int:
        return len(self.gen_bus)

    @property
    def n_branch(self) -> int:
        return len(self.f_bus)

    # index maps --------------------------------------------------------------------------------
    def ext2int(self, ext) -> np.ndarray:
        """Internal indices of external bus numbers ``ext`` (KeyError naming an unknown one)."""
        lookup = {int(b): i for i, b in enumerate(self.bus_ids)}
        ext = np.atleast_1d(ext)
        try:
            return np.array([lookup[int(e)] for e in ext], dtype=int)
        except KeyError as exc:
            raise KeyError(f"bus {exc.args[0]} is not an in-service bus of {self.name}") from None

    def int2ext(self, idx) -> np.ndarray:
        return self.bus_ids[np.atleast_1d(idx)]

    # admittances -------------------------------------------------------------------------------
    def branch_admittances(self):
        """Per-branch two-port admittances (yff, yft, ytf, ytt), MATPOWER's makeYbus model.

        With series admittance ``ys = 1/(r + jx)``, total charging ``b`` and complex ratio
        ``N = tap * exp(j shift)`` at the from end: ``ytt = ys + jb/2``, ``yff = ytt/|N|^2``,
        ``yft = -ys/conj(N)``, ``ytf = -ys/N``.
        """
        ys = 1.0 / (self.r + 1j * self.x)
        n = self.tap * np.exp(1j * self.shift)
        ytt = ys + 0.5j * self.b
        yff = ytt / (n * np.conj(n))
        yft = -ys / np.conj(n)
        ytf = -ys / n
        return yff, yft, ytf, ytt

    def incidence(self):
        """Sparse connection matrices Cf, Ct (n_branch x n_bus) and Cg (n_bus x n_gen)."""
        nl, nb, ng = self.n_branch, self.n_bus, self.n_gen
        cf = sp.csr_matrix((np.ones(nl), (np.arange(nl), self.f_bus)), shape=(nl, nb))
        ct = sp.csr_matrix((np.ones(nl), (np.arange(nl), self.t_bus)), shape=(nl, nb))
        cg = sp.csr_matrix((np.ones(ng), (self.gen_bus, np.arange(ng))), shape=(nb, ng))
        return cf, ct, cg

    def ybus(self):
        """Bus admittance matrix Ybus and branch matrices Yf, Yt (sparse, complex, p.u.)."""
        yff, yft, ytf, ytt = self.branch_admittances()
        cf, ct, _ = self.incidence()
        nl = self.n_branch
        i = np.arange(nl)
        yf = sp.csr_matrix((np.r_[yff, yft], (np.r_[i, i], np.r_[self.f_bus, self.t_bus])), shape=(nl, self.n_bus))
        yt = sp.csr_matrix((np.r_[ytf, ytt], (np.r_[i, i], np.r_[self.f_bus, self.t_bus])), shape=(nl, self.n_bus))
        ysh = self.gs + 1j * self.bs
        yb = cf.T @ yf + ct.T @ yt + sp.diags(ysh)
        return sp.csr_matrix(yb), yf, yt

    # costs -------------------------------------------------------------------------------------
    def gen_cost(self, pg: np.ndarray) -> np.ndarray:
        """Cost of each generator ($/h) at ``pg`` (p.u.)."""
        pg = np.asarray(pg, dtype=float)
        powers = pg[..., None] ** np.arange(self.cost.shape[1])
        return np.sum(self.cost * powers, axis=-1)

    def total_cost(self, pg: np.ndarray) -> float:
        return float(np.sum(self.gen_cost(pg), axis=-1))

    # loads -------------------------------------------------------------------------------------
    def check_loads(self, pd=None, qd=None) -> tuple[np.ndarray, np.ndarray]:
        """Loads (pd, qd) as float arrays of n_bus entries (p.u.; nominal where None); a wrong
        length, NaN or inf raises ValueError naming the network."""
        pd = self.pd if pd is None else np.asarray(pd, float)
        qd = self.qd if qd is None else np.asarray(qd, float)
        if pd.shape != (self.n_bus,) or qd.shape != (self.n_bus,):
            raise ValueError(f"{self.name}: loads must have {self.n_bus} entries each, got {pd.shape}, {qd.shape}")
        if not (np.all(np.isfinite(pd)) and np.all(np.isfinite(qd))):
            raise ValueError(f"{self.name}: loads contain NaN or inf")
        return pd, qd

    # misc --------------------------------------------------------------------------------------
    @property
    def has_angle_limits(self) -> np.ndarray:
        return np.isfinite(self.angmin) | np.isfinite(self.angmax)

    @property
    def has_flow_limits(self) -> np.ndarray:
        return np.isfinite(self.rate_a)

    def fingerprint(self) -> str:
        """SHA-256 over every array that defines the optimisation problem (not the name or path)."""
        h = hashlib.sha256()
        h.update(repr(self.base_mva).encode())
        for arr in (self.bus_ids, self.pd, self.qd, self.gs, self.bs, self.vmin, self.vmax, self.ref,
                    self.gen_bus, self.pmin, self.pmax, self.qmin, self.qmax, self.vg, self.cost,
                    self.f_bus, self.t_bus, self.r, self.x, self.b, self.rate_a, self.tap, self.shift,
                    self.angmin, self.angmax):
            a = np.ascontiguousarray(arr, dtype=float)
            h.update(str(a.shape).encode())
            h.update(a.tobytes())
        return h.hexdigest()

    def summary(self) -> dict:
        return {"case": self.name, "n_bus": self.n_bus, "n_gen": self.n_gen, "n_branch": self.n_branch}

    # validation --------------------------------------------------------------------------------
    def validate(self) -> "Network":
        """Refuse a network no solver can model; returns ``self`` when every check passes.

        Checks, in this order: ``base_mva`` finite and > 0; every numeric column the model uses
        finite (:data:`CHECKED_COLUMNS`; only an absent bound may be infinite: ``-Inf`` for PMIN,
        QMIN, ANGMIN, ``+Inf`` for PMAX, QMAX, RATE_A, ANGMAX); ``VMIN <= VMAX``,
        ``PMIN <= PMAX``, ``QMIN <= QMAX``; generator buses and both branch ends are in-service
        buses of the network and a branch joins two different buses; no branch with r = x = 0;
        finite polynomial cost coefficients; at least one reference bus.  A failure raises
        :class:`NetworkError` naming the file, the line where the reader knows it, the table, the
        row of that table (1-based, as in the file), the column (MATPOWER's name) and what was
        expected.  Run by :func:`from_case` and by every solver built on a network (ACOPF,
        partial Lagrangian, SOC relaxation, power flow)."""
        if not (np.isfinite(self.base_mva) and self.base_mva > 0):
            raise NetworkError(_base_message(self.case, self.source, self.base_mva))
        for name, (table, col, inf_ok) in CHECKED_COLUMNS.items():
            a = np.asarray(getattr(self, name), dtype=float)
            bad = np.isnan(a) | (np.isinf(a) & (np.sign(a) != inf_ok))
            if np.any(bad):
                k = int(np.flatnonzero(bad)[0])
                expected = "a finite number" + {-1: " (or -Inf: no lower limit)", 1: " (or Inf: no upper limit)",
                                                0: ""}[inf_ok]
                file_v = self._file_value(table, k, col, a[k])
                shown = _fmt_value(file_v) if not np.isfinite(file_v) else f"{_fmt_value(a[k])} (in the network)"
                raise self._error(table, k, f"column {mp.column_name(table, col)} = {shown}: expected {expected}")
        for lo, hi, table, clo, chi in (("vmin", "vmax", "bus", mp.VMIN, mp.VMAX),
                                        ("pmin", "pmax", "gen", mp.PMIN, mp.PMAX),
                                        ("qmin", "qmax", "gen", mp.QMIN, mp.QMAX)):
            a, b = getattr(self, lo), getattr(self, hi)
            bad = np.flatnonzero(a > b)
            if bad.size:
                k = int(bad[0])
                nlo, nhi = mp.column_name(table, clo), mp.column_name(table, chi)
                flo, fhi = self._file_value(table, k, clo, np.nan), self._file_value(table, k, chi, np.nan)
                shown = (f"{_fmt_value(flo)} is above {nhi} = {_fmt_value(fhi)}" if flo > fhi else
                         f"{_fmt_value(a[k])} is above {nhi} = {_fmt_value(b[k])} (per unit, in the network)")
                raise self._error(table, k, f"column {nlo} = {shown}: expected {nlo} <= {nhi}")
        for name, table, col in (("gen_bus", "gen", mp.GEN_BUS), ("f_bus", "branch", mp.F_BUS),
                                 ("t_bus", "branch", mp.T_BUS)):
            idx = np.asarray(getattr(self, name))
            bad = np.flatnonzero((idx < 0) | (idx >= self.n_bus))
            if bad.size:
                raise self._error(table, int(bad[0]), f"column {mp.column_name(table, col)}: internal bus index "
                                                      f"{int(idx[bad[0]])}, expected an in-service bus (0..{self.n_bus - 1})")
        loop = np.flatnonzero(self.f_bus == self.t_bus)
        if loop.size:
            k = int(loop[0])
            raise self._error("branch", k, f"columns F_BUS = T_BUS = {int(self.bus_ids[self.f_bus[k]])}: "
                                           f"expected a branch between two different buses")
        zero = np.flatnonzero((self.r == 0) & (self.x == 0))
        if zero.size:
            raise self._error("branch", int(zero[0]), "columns BR_R = BR_X = 0 (zero impedance): "
                                                      "expected a non-zero impedance r + jx")
        bad = np.flatnonzero(~np.all(np.isfinite(self.cost), axis=1))
        if bad.size:
            k = int(bad[0])
            j = int(np.flatnonzero(~np.isfinite(self.cost[k]))[0])  # ascending power of pg
            col, value = None, self.cost[k, j]
            if self.case is not None and self.case.gencost is not None:
                row = self.case.gencost[self._file_row("gencost", k)]
                n = int(row[mp.NCOST])
                col = mp.COST + n - 1 - j  # MATPOWER lists c(n-1) ... c0
                value = row[col]
            where = f"column {mp.column_name('gencost', col)} (column {col + 1})" if col is not None else "a COST column"
            raise self._error("gencost", k, f"{where}, the coefficient of pg^{j}, = {_fmt_value(value)}: "
                                            f"expected a finite number")
        if len(self.ref) == 0:
            raise NetworkError(f"{self.source}: no reference bus (type 3) in mpc.bus")
        return self

    def _file_row(self, table: str, k: int) -> int:
        """Row (0-based) of the file's ``table`` of internal element ``k``."""
        rows = {"bus": self.bus_rows, "gen": self.gen_rows, "gencost": self.gen_rows,
                "branch": self.branch_rows}[table]
        return int(rows[k]) if 0 <= k < len(rows) else k

    def _file_value(self, table: str, k: int, col: int, fallback: float) -> float:
        """The file's value (MATPOWER units) behind entry ``k`` of a per-unit array, else ``fallback``."""
        tab = self.case.tables.get(table) if self.case is not None else None
        row = self._file_row(table, k)
        if tab is not None and row < tab.shape[0] and col < tab.shape[1]:
            return float(tab[row, col])
        return float(fallback)

    def _error(self, table: str, k: int, what: str) -> NetworkError:
        """NetworkError ``file:line: mpc.TABLE row R (bus N): what`` for internal element ``k``."""
        row = self._file_row(table, k)
        label = ""
        if table == "bus" and 0 <= k < self.n_bus:
            label = f" (bus {int(self.bus_ids[k])})"
        elif table in ("gen", "gencost") and 0 <= k < len(self.gen_bus) and 0 <= self.gen_bus[k] < self.n_bus:
            label = f" (generator at bus {int(self.bus_ids[self.gen_bus[k]])})"
        elif table == "branch" and 0 <= k < self.n_branch and 0 <= self.f_bus[k] < self.n_bus \
                and 0 <= self.t_bus[k] < self.n_bus:
            label = f" (bus {int(self.bus_ids[self.f_bus[k]])} - bus {int(self.bus_ids[self.t_bus[k]])})"
        return NetworkError(f"{_where(self.case, self.source, table, row)}mpc.{table} row {row + 1}{label}, {what}")

    def to_case(self) -> MatpowerCase:
        """The file-level case this network was built from (modifications applied)."""
        if self.case is None:
            raise NetworkError(f"{self.name}: network has no source case")
        return self.case


# ------------------------------------------------------------------------------------------------
# Validation helpers
# ------------------------------------------------------------------------------------------------

#: Per-unit arrays that :meth:`Network.validate` requires finite: name -> (file table, MATPOWER
#: column, the one infinity allowed: -1 for an absent lower bound, +1 for an absent upper, 0 none).
CHECKED_COLUMNS: dict[str, tuple[str, int, int]] = {
    "pd": ("bus", mp.PD, 0), "qd": ("bus", mp.QD, 0), "gs": ("bus", mp.GS, 0), "bs": ("bus", mp.BS, 0),
    "vm0": ("bus", mp.VM, 0), "va0": ("bus", mp.VA, 0), "vmax": ("bus", mp.VMAX, 0), "vmin": ("bus", mp.VMIN, 0),
    "pg0": ("gen", mp.PG, 0), "qg0": ("gen", mp.QG, 0), "qmax": ("gen", mp.QMAX, 1), "qmin": ("gen", mp.QMIN, -1),
    "vg": ("gen", mp.VG, 0), "pmax": ("gen", mp.PMAX, 1), "pmin": ("gen", mp.PMIN, -1),
    "r": ("branch", mp.BR_R, 0), "x": ("branch", mp.BR_X, 0), "b": ("branch", mp.BR_B, 0),
    "rate_a": ("branch", mp.RATE_A, 1), "tap": ("branch", mp.TAP, 0), "shift": ("branch", mp.SHIFT, 0),
    "angmin": ("branch", mp.ANGMIN, -1), "angmax": ("branch", mp.ANGMAX, 1),
}


def _fmt_value(v: float) -> str:
    v = float(v)
    if np.isnan(v):
        return "NaN"
    if np.isinf(v):
        return "Inf" if v > 0 else "-Inf"
    return f"{v:g}"


def _where(case: MatpowerCase | None, source: str, table: str | None, row: int | None) -> str:
    """``file:line: `` of row ``row`` (0-based) of ``table``, or ``file: `` where the line is unknown."""
    line = case.row_line(table, row) if case is not None and table is not None and row is not None else 0
    return f"{source}:{line}: " if line else f"{source}: "


def _base_message(case: MatpowerCase | None, source: str, base) -> str:
    line = case.field_lines.get("baseMVA", 0) if case is not None else 0
    prefix = f"{source}:{line}: " if line else f"{source}: "
    return f"{prefix}mpc.baseMVA = {_fmt_value(base)}: expected a finite number > 0 (the system MVA base)"


def _check_structure(case: MatpowerCase) -> None:
    """The columns :func:`from_case` needs to build the network at all: bus numbers (positive
    integers), bus types (1-4), generator and branch bus numbers (integers), status flags (finite),
    gencost MODEL and NCOST (integers); and ``baseMVA`` (finite, > 0).  Raises NetworkError naming
    file, line, table, row and column."""
    base = case.base_mva
    if not (np.isfinite(base) and base > 0):
        raise NetworkError(_base_message(case, case.path, base))

    def refuse(table, col, ok, expected):
        tab = case.tables[table]
        if col >= tab.shape[1]:
            return
        v = tab[:, col]
        with np.errstate(invalid="ignore"):
            bad = np.flatnonzero(~ok(v))
        if bad.size:
            k = int(bad[0])
            bus = case.bus[k, mp.BUS_I] if table == "bus" else np.nan
            label = f" (bus {int(bus)})" if np.isfinite(bus) and bus == np.round(bus) else ""
            raise NetworkError(f"{_where(case, case.path, table, k)}mpc.{table} row {k + 1}{label}, column "
                               f"{mp.column_name(table, col)} = {_fmt_value(v[k])}: expected {expected}")

    def integer(v):
        return np.isfinite(v) & (v == np.round(v))

    refuse("bus", mp.BUS_I, lambda v: integer(v) & (v > 0), "a positive integer bus number")
    refuse("bus", mp.BUS_TYPE, lambda v: np.isin(v, (mp.PQ, mp.PV, mp.REF, mp.NONE)),
           "1 (PQ), 2 (PV), 3 (reference) or 4 (isolated)")
    refuse("gen", mp.GEN_BUS, integer, "an integer bus number")
    refuse("gen", mp.GEN_STATUS, np.isfinite, "a finite status (> 0 in service, else out of service)")
    refuse("branch", mp.F_BUS, integer, "an integer bus number")
    refuse("branch", mp.T_BUS, integer, "an integer bus number")
    refuse("branch", mp.BR_STATUS, np.isfinite, "a finite status (> 0 in service, else out of service)")
    if case.gencost is not None and case.gencost.size:
        refuse("gencost", mp.MODEL, np.isfinite, "1 (piecewise linear) or 2 (polynomial)")
        refuse("gencost", mp.NCOST, lambda v: integer(v) & (v >= 0), "a non-negative integer number of coefficients")


def _cost_coefficients(case: MatpowerCase, gen_rows: np.ndarray) -> np.ndarray:
    """Polynomial costs of the given gen rows as ascending p.u. coefficients ($/h)."""
    gc = case.gencost
    ng_file = case.gen.shape[0]
    if gc is None:
        raise NetworkError(f"{case.path}: no mpc.gencost table; an OPF needs generator costs")
    if gc.shape[0] not in (ng_file, 2 * ng_file):
        raise NetworkError(f"{case.path}: mpc.gencost has {gc.shape[0]} rows for {ng_file} generators")
    if gc.shape[0] == 2 * ng_file and np.any(gc[ng_file:, COST_SLICE] != 0):
        raise NetworkError(f"{case.path}: reactive-power costs (mpc.gencost rows {ng_file + 1}..) are not supported")
    rows = gc[gen_rows]
    if np.any(rows[:, mp.MODEL] == mp.PW_LINEAR):
        bad = gen_rows[rows[:, mp.MODEL] == mp.PW_LINEAR][0] + 1
        raise NetworkError(
            f"{case.path}:{case.row_line('gencost', bad - 1)}: mpc.gencost row {bad} uses piecewise-linear model 1, which acopfbench does not support "
            f"(convert it to polynomial model 2)")
    if np.any(rows[:, mp.MODEL] != mp.POLYNOMIAL):
        bad = gen_rows[rows[:, mp.MODEL] != mp.POLYNOMIAL][0] + 1
        raise NetworkError(f"{case.path}:{case.row_line('gencost', bad - 1)}: mpc.gencost row {bad}: unknown cost model {gc[bad - 1, mp.MODEL]:g}")
    ncost = rows[:, mp.NCOST].astype(int)
    deg = int(ncost.max()) - 1 if len(ncost) else 0
    coef = np.zeros((len(rows), max(deg + 1, 1)))
    for k, (row, n) in enumerate(zip(rows, ncost)):
        if mp.COST + n > row.shape[0]:
            raise NetworkError(f"{case.path}: mpc.gencost row {gen_rows[k] + 1} has NCOST={n} but too few columns")
        desc = row[mp.COST:mp.COST + n]  # c(n-1) ... c0, in $/h per MW^k
        for power, c in enumerate(desc[::-1]):
            coef[k, power] = c * case.base_mva ** power
    return coef


COST_SLICE = slice(mp.COST, None)


def from_case(case: MatpowerCase) -> Network:
    """Build the per-unit :class:`Network` of a parsed case (MATPOWER's ext2int conventions) and
    validate it (:meth:`Network.validate`)."""
    _check_structure(case)
    with np.errstate(invalid="ignore", divide="ignore"):  # NaN passes through, validate() names it
        return _build(case).validate()


def _build(case: MatpowerCase) -> Network:
    bus, gen, branch = case.bus, case.gen, case.branch
    base = case.base_mva
    bus_ids_all = bus[:, mp.BUS_I].astype(int)
    if len(set(bus_ids_all.tolist())) != len(bus_ids_all):
        raise NetworkError(f"{case.path}: duplicate bus numbers in mpc.bus")
    keep_bus = bus[:, mp.BUS_TYPE] != mp.NONE
    bus_ids = bus_ids_all[keep_bus]
    lookup = {b: i for i, b in enumerate(bus_ids.tolist())}
    known = set(bus_ids_all.tolist())

    def _map(table, col):
        ids = case.tables[table][:, col]
        for k, b in enumerate(ids):
            if int(b) not in known:
                raise NetworkError(f"{_where(case, case.path, table, k)}mpc.{table} row {k + 1}, column "
                                   f"{mp.column_name(table, col)} refers to bus {int(b)}, not in mpc.bus: "
                                   f"expected the number of a bus of mpc.bus")
        return np.array([lookup.get(int(b), -1) for b in ids], dtype=int)

    g_bus_all = _map("gen", mp.GEN_BUS)
    f_all = _map("branch", mp.F_BUS)
    t_all = _map("branch", mp.T_BUS)
    g_rows = np.flatnonzero((gen[:, mp.GEN_STATUS] > 0) & (g_bus_all >= 0))
    br_rows = np.flatnonzero((branch[:, mp.BR_STATUS] > 0) & (f_all >= 0) & (t_all >= 0))
    b = bus[keep_bus]
    g = gen[g_rows]
    br = branch[br_rows]

    ref = np.flatnonzero(b[:, mp.BUS_TYPE] == mp.REF)
    if len(ref) == 0:
        raise NetworkError(f"{case.path}: no reference bus (type 3) in mpc.bus")

    tap = br[:, mp.TAP].copy()
    tap[tap == 0] = 1.0
    rate = br[:, mp.RATE_A] / base
    rate = np.where((rate > 0) | np.isnan(rate), rate, np.inf)  # NaN kept for validate() to name
    # MATPOWER's opf_setup: a branch is angle-constrained when either limit is non-zero and inside
    # (-360, 360) degrees; its limits then apply as given, with values beyond +-360 as +-inf.
    if br.shape[1] > mp.ANGMAX:
        lo_deg, hi_deg = br[:, mp.ANGMIN], br[:, mp.ANGMAX]
        limited = ((lo_deg != 0) & (lo_deg > -360)) | ((hi_deg != 0) & (hi_deg < 360))
        # ... and, as in MATPOWER's makeAang, a zero limit leaves that side unconstrained.
        angmin = np.where(limited & (lo_deg != 0) & (lo_deg > -360), np.deg2rad(lo_deg), -np.inf)
        angmax = np.where(limited & (hi_deg != 0) & (hi_deg < 360), np.deg2rad(hi_deg), np.inf)
        angmin[np.isnan(lo_deg)], angmax[np.isnan(hi_deg)] = np.nan, np.nan  # for validate() to name
    else:
        angmin, angmax = np.full(len(br), -np.inf), np.full(len(br), np.inf)

    return Network(
        name=case.name,
        source=case.path,
        base_mva=base,
        bus_ids=bus_ids,
        bus_rows=np.flatnonzero(keep_bus),
        bus_type=b[:, mp.BUS_TYPE].astype(int),
        pd=b[:, mp.PD] / base,
        qd=b[:, mp.QD] / base,
        gs=b[:, mp.GS] / base,
        bs=b[:, mp.BS] / base,
        vmin=b[:, mp.VMIN].copy(),
        vmax=b[:, mp.VMAX].copy(),
        vm0=b[:, mp.VM].copy(),
        va0=np.deg2rad(b[:, mp.VA]),
        ref=ref,
        gen_bus=g_bus_all[g_rows],
        gen_rows=g_rows,
        pmin=g[:, mp.PMIN] / base,
        pmax=g[:, mp.PMAX] / base,
        qmin=g[:, mp.QMIN] / base,
        qmax=g[:, mp.QMAX] / base,
        vg=g[:, mp.VG].copy(),
        pg0=g[:, mp.PG] / base,
        qg0=g[:, mp.QG] / base,
        cost=_cost_coefficients(case, g_rows),
        f_bus=f_all[br_rows],
        t_bus=t_all[br_rows],
        branch_rows=br_rows,
        r=br[:, mp.BR_R].copy(),
        x=br[:, mp.BR_X].copy(),
        b=br[:, mp.BR_B].copy(),
        rate_a=rate,
        tap=tap,
        shift=np.deg2rad(br[:, mp.SHIFT]),
        angmin=angmin,
        angmax=angmax,
        case=case,
    )


def read_network(path: str | Path) -> Network:
    """Read a MATPOWER file into a :class:`Network` (errors name the file and line)."""
    return from_case(read_case(path))
