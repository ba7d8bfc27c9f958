"""The checks that refuse a network no solver can model, each naming file, line, table, row and column.

:func:`check_structure` runs on the parsed case before the network is built (the columns the
build itself needs); :func:`validate_network` (``Network.validate``) on the per-unit network.
Every failure is a :class:`~acopfbench.core.errors.NetworkError` whose message starts ``file:line:``
where the reader knows the line, names the table's row (1-based, as in the file) and MATPOWER's
column name, and says what was expected.
"""

from __future__ import annotations

import numpy as np

from acopfbench.grid import matpower as mp
from acopfbench.core.errors import NetworkError
from acopfbench.grid.matpower import MatpowerCase


def validate_network(net):
    """Refuse a network no solver can model; returns ``net`` when every check passes.

    Checks, in this order: ``base_mva`` finite and > 0; every numeric column the model uses
    finite (:data:`CHECKED_COLUMNS`; only an absent bound may be infinite: ``-Inf`` for PMIN,
    QMIN, ANGMIN, ``+Inf`` for PMAX, QMAX, RATE_A, ANGMAX); ``VMIN <= VMAX``,
    ``PMIN <= PMAX``, ``QMIN <= QMAX``; generator buses and both branch ends are in-service
    buses of the network and a branch joins two different buses; no branch with r = x = 0;
    finite polynomial cost coefficients; at least one reference bus, and one in each island, whose
    load has a generator (:func:`_check_islands`).  A failure raises
    :class:`NetworkError` naming the file, the line where the reader knows it, the table, the
    row of that table (1-based, as in the file), the column (MATPOWER's name) and what was
    expected."""
    if not (np.isfinite(net.base_mva) and net.base_mva > 0):
        raise NetworkError(_base_message(net.case, net.source, net.base_mva))
    _check_finite(net)
    _check_bound_order(net)
    _check_topology(net)
    _check_costs(net)
    if len(net.ref) == 0:
        raise NetworkError(f"{net.source}: no reference bus (type 3) in mpc.bus")
    _check_islands(net)
    return net


def _check_islands(net) -> None:
    """Each island (connected component of the in-service buses through in-service branches) has
    a reference bus, which fixes its angles, and a generator where it has a load or a shunt (an
    island without either has arbitrary angles or no feasible point; MATPOWER's ``find_islands``
    finds the same components)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = net.n_bus
    adj = coo_matrix((np.ones(net.n_branch), (net.f_bus, net.t_bus)), shape=(n, n))
    n_islands, label = connected_components(adj, directed=False)
    if n_islands == 1:
        return
    has_ref = np.zeros(n_islands, bool)
    has_ref[label[net.ref]] = True
    has_gen = np.zeros(n_islands, bool)
    has_gen[label[net.gen_bus]] = True
    demand = np.abs(net.pd) + np.abs(net.qd) + np.abs(net.gs) + np.abs(net.bs) > 0  # a load or a shunt
    loaded = np.bincount(label, weights=demand, minlength=n_islands) > 0
    for island in np.argsort([np.min(np.flatnonzero(label == c)) for c in range(n_islands)]):
        buses = np.flatnonzero(label == island)
        if loaded[island] and not has_gen[island]:
            why = ("load (or a shunt) and no in-service generator: no power can reach it; expected a generator "
                   "in every island with load (connect it, or take its buses out with type 4)")
        elif not has_ref[island]:
            why = ("no reference bus (type 3): its voltage angles would be arbitrary; expected one reference "
                   "bus per island (make one of its generator buses type 3, or take its buses out with type 4)")
        else:
            continue
        names = ", ".join(str(int(b)) for b in net.bus_ids[buses[:8]]) + (" ..." if len(buses) > 8 else "")
        what = f"buses {names} ({len(buses)} of {n}) form" if len(buses) > 1 else f"bus {names} (1 of {n}) is"
        raise NetworkError(f"{where(net.case, net.source, 'bus', _file_row(net, 'bus', int(buses[0])))}mpc.bus: "
                           f"{what} an island, joined to the rest by no in-service branch, with {why}")


def _check_finite(net) -> None:
    """Every column of :data:`CHECKED_COLUMNS` finite (but for the one infinity it allows)."""
    for name, (table, col, inf_ok) in CHECKED_COLUMNS.items():
        a = np.asarray(getattr(net, name), dtype=float)
        bad = np.isnan(a) | (np.isinf(a) & (np.sign(a) != inf_ok))
        if np.any(bad):
            k = int(np.flatnonzero(bad)[0])
            expected = "a finite number" + {-1: " (or -Inf: no lower limit)", 1: " (or Inf: no upper limit)",
                                            0: ""}[inf_ok]
            file_v = _file_value(net, table, k, col, a[k])
            shown = _fmt_value(file_v) if not np.isfinite(file_v) else f"{_fmt_value(a[k])} (in the network)"
            raise _error(net, table, k, f"column {mp.column_name(table, col)} = {shown}: expected {expected}")


def _check_bound_order(net) -> None:
    """``VMIN <= VMAX``, ``PMIN <= PMAX``, ``QMIN <= QMAX``."""
    for lo, hi, table, clo, chi in (("vmin", "vmax", "bus", mp.VMIN, mp.VMAX),
                                    ("pmin", "pmax", "gen", mp.PMIN, mp.PMAX),
                                    ("qmin", "qmax", "gen", mp.QMIN, mp.QMAX)):
        a, b = getattr(net, lo), getattr(net, hi)
        bad = np.flatnonzero(a > b)
        if bad.size:
            k = int(bad[0])
            nlo, nhi = mp.column_name(table, clo), mp.column_name(table, chi)
            flo, fhi = _file_value(net, table, k, clo, np.nan), _file_value(net, table, k, chi, np.nan)
            shown = (f"{_fmt_value(flo)} is above {nhi} = {_fmt_value(fhi)}" if flo > fhi else
                     f"{_fmt_value(a[k])} is above {nhi} = {_fmt_value(b[k])} (per unit, in the network)")
            raise _error(net, table, k, f"column {nlo} = {shown}: expected {nlo} <= {nhi}")


def _check_topology(net) -> None:
    """Generator buses and branch ends are in-service buses; no self-loop; no zero impedance."""
    for name, table, col in (("gen_bus", "gen", mp.GEN_BUS), ("f_bus", "branch", mp.F_BUS),
                             ("t_bus", "branch", mp.T_BUS)):
        idx = np.asarray(getattr(net, name))
        bad = np.flatnonzero((idx < 0) | (idx >= net.n_bus))
        if bad.size:
            raise _error(net, table, int(bad[0]), f"column {mp.column_name(table, col)}: internal bus index "
                                                  f"{int(idx[bad[0]])}, expected an in-service bus (0..{net.n_bus - 1})")
    loop = np.flatnonzero(net.f_bus == net.t_bus)
    if loop.size:
        k = int(loop[0])
        raise _error(net, "branch", k, f"columns F_BUS = T_BUS = {int(net.bus_ids[net.f_bus[k]])}: "
                                       f"expected a branch between two different buses")
    zero = np.flatnonzero((net.r == 0) & (net.x == 0))
    if zero.size:
        raise _error(net, "branch", int(zero[0]), "columns BR_R = BR_X = 0 (zero impedance): "
                                                  "expected a non-zero impedance r + jx")


def _check_costs(net) -> None:
    """Finite polynomial cost coefficients (the message names the file's COST column)."""
    bad = np.flatnonzero(~np.all(np.isfinite(net.cost), axis=1))
    if bad.size:
        k = int(bad[0])
        j = int(np.flatnonzero(~np.isfinite(net.cost[k]))[0])  # ascending power of pg
        col, value = None, net.cost[k, j]
        if net.case is not None and net.case.gencost is not None:
            row = net.case.gencost[_file_row(net, "gencost", k)]
            n = int(row[mp.NCOST])
            col = mp.COST + n - 1 - j  # MATPOWER lists c(n-1) ... c0
            value = row[col]
        where_ = f"column {mp.column_name('gencost', col)} (column {col + 1})" if col is not None else "a COST column"
        raise _error(net, "gencost", k, f"{where_}, the coefficient of pg^{j}, = {_fmt_value(value)}: "
                                        f"expected a finite number")


def _file_row(net, table: str, k: int) -> int:
    """Row (0-based) of the file's ``table`` of internal element ``k``."""
    rows = {"bus": net.bus_rows, "gen": net.gen_rows, "gencost": net.gen_rows,
            "branch": net.branch_rows}[table]
    return int(rows[k]) if 0 <= k < len(rows) else k


def _file_value(net, table: str, k: int, col: int, fallback: float) -> float:
    """The file's value (MATPOWER units) behind entry ``k`` of a per-unit array, else ``fallback``."""
    tab = net.case.tables.get(table) if net.case is not None else None
    row = _file_row(net, table, k)
    if tab is not None and row < tab.shape[0] and col < tab.shape[1]:
        return float(tab[row, col])
    return float(fallback)


def _error(net, table: str, k: int, what: str) -> NetworkError:
    """NetworkError ``file:line: mpc.TABLE row R (bus N): what`` for internal element ``k``."""
    row = _file_row(net, table, k)
    label = ""
    if table == "bus" and 0 <= k < net.n_bus:
        label = f" (bus {int(net.bus_ids[k])})"
    elif table in ("gen", "gencost") and 0 <= k < len(net.gen_bus) and 0 <= net.gen_bus[k] < net.n_bus:
        label = f" (generator at bus {int(net.bus_ids[net.gen_bus[k]])})"
    elif table == "branch" and 0 <= k < net.n_branch and 0 <= net.f_bus[k] < net.n_bus \
            and 0 <= net.t_bus[k] < net.n_bus:
        label = f" (bus {int(net.bus_ids[net.f_bus[k]])} - bus {int(net.bus_ids[net.t_bus[k]])})"
    return NetworkError(f"{where(net.case, net.source, table, row)}mpc.{table} row {row + 1}{label}, {what}")



#: Per-unit arrays that :func:`validate_network` requires finite: name -> (file table, MATPOWER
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


def where(case: MatpowerCase | None, source: str, table: str | None, row: int | None) -> str:
    """``file:line: `` of row ``row`` (0-based) of ``table``, or ``file: `` where the line is unknown."""
    line = case.row_line(table, row) if case is not None and table is not None and row is not None else 0
    return f"{source}:{line}: " if line else f"{source}: "


def _base_message(case: MatpowerCase | None, source: str, base) -> str:
    line = case.field_lines.get("baseMVA", 0) if case is not None else 0
    prefix = f"{source}:{line}: " if line else f"{source}: "
    return f"{prefix}mpc.baseMVA = {_fmt_value(base)}: expected a finite number > 0 (the system MVA base)"


def check_structure(case: MatpowerCase) -> None:
    """The columns :func:`~acopfbench.grid.network.from_case` needs to build the network at all: bus numbers (positive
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
            raise NetworkError(f"{where(case, case.path, table, k)}mpc.{table} row {k + 1}{label}, column "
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
        _check_cost_columns(case)


def _check_cost_columns(case: MatpowerCase) -> None:
    """Each gencost row has the columns its NCOST asks for (NCOST coefficients for the polynomial
    model 2, NCOST (x, y) pairs for model 1), checked before any array is sized by NCOST."""
    gc = case.gencost
    need = np.where(gc[:, mp.MODEL] == mp.PW_LINEAR, 2, 1) * gc[:, mp.NCOST]
    bad = np.flatnonzero(mp.COST + need > gc.shape[1])
    if bad.size:
        k = int(bad[0])
        what = "(x, y) pairs" if gc[k, mp.MODEL] == mp.PW_LINEAR else "coefficients"
        raise NetworkError(f"{where(case, case.path, 'gencost', k)}mpc.gencost row {k + 1}, column NCOST = "
                           f"{_fmt_value(gc[k, mp.NCOST])}: asks for that many cost {what}, but the row has "
                           f"{gc.shape[1] - mp.COST} column(s) after NCOST: expected NCOST <= "
                           f"{(gc.shape[1] - mp.COST) // (2 if gc[k, mp.MODEL] == mp.PW_LINEAR else 1)}")
