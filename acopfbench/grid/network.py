"""The network in per-unit arrays: buses, generators, branches, costs, admittances and index maps.

Everything inside is per unit on ``base_mva`` and radians; MW, MVAr and degrees appear only where
data enters (:func:`from_case`; the parsed case stays in ``Network.case``).  Out-of-service generators and
branches and isolated buses (type 4) are dropped; the external-to-internal bus map is kept
(``bus_ids[i]`` is the external number of internal bus ``i``; :meth:`Network.ext2int` inverts it),
as are the rows of the file that each generator and branch came from.
"""

from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from acopfbench.grid import matpower as mp
from acopfbench.core.errors import NetworkError
from acopfbench.grid.matpower import MatpowerCase, read_case
from acopfbench.grid.validation import check_structure, validate_network, where

log = logging.getLogger(__name__)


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
    rate_a: np.ndarray  # p.u., |RATE_A| (MATPOWER's reading of a negative one), inf where the file has 0 (unlimited)
    tap: np.ndarray  # off-nominal ratio (1 where the file has 0)
    shift: np.ndarray  # rad
    angmin: np.ndarray  # rad, -inf where the file has <= -360 degrees
    angmax: np.ndarray  # rad, +inf where the file has >= 360 degrees
    case: MatpowerCase | None = field(default=None, repr=False)
    warnings: list[str] = field(default_factory=list, repr=False)  # what the reader corrected, and why
    #: the network this one was made from by :func:`acopfbench.grid.modify.apply_modifications`, and the
    #: modifications applied (none for a network as its file gives it)
    modified_from: str | None = None
    modifications: list = field(default_factory=list)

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
        """Refuse a network no solver can model; returns ``self`` when every check passes (the
        checks and their messages: :func:`acopfbench.grid.validation.validate_network`).  Run by
        :func:`from_case` and by every solver built on a network (ACOPF, partial Lagrangian, SOC
        relaxation, power flow)."""
        return validate_network(self)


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
    check_structure(case)
    with np.errstate(invalid="ignore", divide="ignore"):  # NaN passes through, validate() names it
        return _build(case).validate()


def _internal_buses(case: MatpowerCase) -> tuple[np.ndarray, np.ndarray]:
    """(in-service mask of the file's bus rows, external numbers of the in-service buses): the
    internal bus ``i`` is the ``i``-th bus of type 1-3; numbers must be unique."""
    bus_ids_all = case.bus[:, mp.BUS_I].astype(int)
    ids, counts = np.unique(bus_ids_all, return_counts=True)
    if np.any(counts > 1):
        dup = ids[counts > 1]
        rows = np.flatnonzero(bus_ids_all == dup[0])
        more = f"; also duplicated: {', '.join(str(b) for b in dup[1:6])}{' ...' if len(dup) > 6 else ''}" \
            if len(dup) > 1 else ""
        raise NetworkError(f"{where(case, case.path, 'bus', int(rows[1]))}mpc.bus rows "
                           f"{', '.join(str(r + 1) for r in rows)}: duplicate bus number BUS_I = {dup[0]}{more}: "
                           f"expected a unique number per bus")
    keep_bus = case.bus[:, mp.BUS_TYPE] != mp.NONE
    return keep_bus, bus_ids_all[keep_bus]


def _bus_column(case: MatpowerCase, table: str, col: int, bus_ids: np.ndarray) -> np.ndarray:
    """Internal bus index of each row's bus number in column ``col`` of ``table`` (-1 for an
    isolated bus); a number that is not in mpc.bus raises NetworkError naming row and column."""
    known = set(case.bus[:, mp.BUS_I].astype(int).tolist())
    lookup = {b: i for i, b in enumerate(bus_ids.tolist())}
    ids = case.tables[table][:, col]
    for k, b in enumerate(ids):
        if int(b) not in known:
            raise NetworkError(f"{where(case, case.path, table, k)}mpc.{table} row {k + 1}, column "
                               f"{mp.column_name(table, col)} refers to bus {int(b)}, not in mpc.bus: "
                               f"expected the number of a bus of mpc.bus")
    return np.array([lookup.get(int(b), -1) for b in ids], dtype=int)


def _branch_limits(br: np.ndarray, base: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(tap, rate_a, angmin, angmax) of the in-service branch rows ``br``, per unit and radians."""
    tap = br[:, mp.TAP].copy()
    tap[tap == 0] = 1.0
    rate = np.abs(br[:, mp.RATE_A]) / base  # MATPOWER limits |S|^2 <= RATE_A^2: a negative rating is |RATE_A|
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
    return tap, rate, angmin, angmax


def _build(case: MatpowerCase) -> Network:
    """The per-unit network of the in-service buses, generators and branches of ``case``."""
    bus, gen, branch = case.bus, case.gen, case.branch
    base = case.base_mva
    keep_bus, bus_ids = _internal_buses(case)
    g_bus_all = _bus_column(case, "gen", mp.GEN_BUS, bus_ids)
    f_all = _bus_column(case, "branch", mp.F_BUS, bus_ids)
    t_all = _bus_column(case, "branch", mp.T_BUS, bus_ids)
    g_rows = np.flatnonzero((gen[:, mp.GEN_STATUS] > 0) & (g_bus_all >= 0))
    br_rows = np.flatnonzero((branch[:, mp.BR_STATUS] > 0) & (f_all >= 0) & (t_all >= 0))
    b = bus[keep_bus]
    g = gen[g_rows]
    br = branch[br_rows]

    ref = np.flatnonzero(b[:, mp.BUS_TYPE] == mp.REF)
    if len(ref) == 0:
        raise NetworkError(f"{case.path}: no reference bus (type 3) in mpc.bus")
    tap, rate, angmin, angmax = _branch_limits(br, base)
    notes = _negative_rating_notes(case, br_rows)

    net = Network(
        name=case.name, source=case.path, base_mva=base, case=case,
        bus_ids=bus_ids, bus_rows=np.flatnonzero(keep_bus), bus_type=b[:, mp.BUS_TYPE].astype(int),
        pd=b[:, mp.PD] / base, qd=b[:, mp.QD] / base, gs=b[:, mp.GS] / base, bs=b[:, mp.BS] / base,
        vmin=b[:, mp.VMIN].copy(), vmax=b[:, mp.VMAX].copy(), vm0=b[:, mp.VM].copy(),
        va0=np.deg2rad(b[:, mp.VA]), ref=ref,
        gen_bus=g_bus_all[g_rows], gen_rows=g_rows, pmin=g[:, mp.PMIN] / base, pmax=g[:, mp.PMAX] / base,
        qmin=g[:, mp.QMIN] / base, qmax=g[:, mp.QMAX] / base, vg=g[:, mp.VG].copy(), pg0=g[:, mp.PG] / base,
        qg0=g[:, mp.QG] / base, cost=_cost_coefficients(case, g_rows),
        f_bus=f_all[br_rows], t_bus=t_all[br_rows], branch_rows=br_rows, r=br[:, mp.BR_R].copy(),
        x=br[:, mp.BR_X].copy(), b=br[:, mp.BR_B].copy(), rate_a=rate, tap=tap, shift=np.deg2rad(br[:, mp.SHIFT]),
        angmin=angmin, angmax=angmax,
    )
    for note in notes:
        log.warning("%s", note)
    net.warnings.extend(notes)
    return net


def _negative_rating_notes(case: MatpowerCase, br_rows: np.ndarray) -> list[str]:
    """The warning on the in-service branches with a negative RATE_A, which are read as MATPOWER
    reads them (the limit ``|S|^2 <= RATE_A^2``, i.e. ``|RATE_A|``); empty when there are none."""
    rates = case.branch[br_rows, mp.RATE_A]
    neg = br_rows[rates < 0]
    if not neg.size:
        return []
    k = int(neg[0])
    f, t = (int(case.branch[k, c]) for c in (mp.F_BUS, mp.T_BUS))
    v = float(case.branch[k, mp.RATE_A])
    more = f" (and {neg.size - 1} more branch(es): rows {', '.join(str(r + 1) for r in neg[1:6])}" \
           f"{' ...' if neg.size > 6 else ''})" if neg.size > 1 else ""
    return [f"{where(case, case.path, 'branch', k)}mpc.branch row {k + 1} (bus {f} - bus {t}), column RATE_A = "
            f"{v:g}{more}: a negative rating, read as MATPOWER reads it, the limit |RATE_A| = {abs(v):g} MVA"]


def read_network(path: str | Path) -> Network:
    """Read a MATPOWER file into a :class:`Network` (errors name the file and line)."""
    return from_case(read_case(path))
