"""The fields of a MATPOWER ``mpc`` struct the reader knows, and what each must hold: ``baseMVA`` one
number, the tables (``bus``, ``gen``, ``branch``, ``gencost``) two-dimensional with at least
MATPOWER's columns and one row.

The reader (:mod:`acopfbench.grid.matpower`) checks every assignment to one of these fields when it
is read (:func:`check_value`) and every table's shape after every statement (:func:`check_shapes`),
so a statement that cannot be applied (``mpc.branch = 5;``, ``mpc.baseMVA = 'abc';``) is refused at
its own line, never recorded as an applied modification.
"""

from __future__ import annotations

import numpy as np

#: Tables and the fewest columns MATPOWER's format gives each (idx_bus, idx_gen, idx_brch; gencost:
#: MODEL, STARTUP, SHUTDOWN, NCOST).
TABLE_COLUMNS = {"bus": 13, "gen": 10, "branch": 11, "gencost": 4}

#: The tables a case must have.
REQUIRED_TABLES = {k: TABLE_COLUMNS[k] for k in ("bus", "gen", "branch")}

#: Scalar fields and what they mean (for messages).
SCALAR_FIELDS = {"baseMVA": "the system MVA base, e.g. 'mpc.baseMVA = 100;'"}


def describe(value) -> str:
    """A short description of an assigned value for messages: ``'abc'``, ``5``, ``a 1x3 table``."""
    if isinstance(value, str):
        return repr(value)
    arr = np.asarray(value)
    if arr.ndim == 0:
        return f"{float(arr):g}"
    shape = arr.shape if arr.ndim == 2 else (1, arr.size) if arr.ndim == 1 else arr.shape
    return f"a {'x'.join(str(n) for n in shape)} table"


def check_value(field: str, value) -> str | None:
    """What is wrong with assigning ``value`` (text, a number or an array) to ``mpc.<field>``:
    ``None`` when it fits, else a message saying what was expected.  A 1x1 table is a number."""
    if field in SCALAR_FIELDS:
        arr = None if isinstance(value, str) else np.asarray(value, dtype=float)
        if arr is None or arr.size != 1:
            return f"mpc.{field} = {describe(value)}: expected one number ({SCALAR_FIELDS[field]})"
        return None
    if field in TABLE_COLUMNS:
        if isinstance(value, str) or np.ndim(value) == 0:
            return (f"mpc.{field} = {describe(value)}: expected a table with at least {TABLE_COLUMNS[field]} "
                    f"columns ('mpc.{field} = [ ... ];'); a {'text' if isinstance(value, str) else 'number'} "
                    f"cannot replace it")
    return None


def as_scalar(value) -> float:
    """The number of a value :func:`check_value` accepted for a scalar field."""
    return float(np.asarray(value, dtype=float).reshape(-1)[0])


def check_shapes(tables: dict[str, np.ndarray]) -> str | None:
    """The first known table whose shape is not MATPOWER's (fewer rows than one, fewer columns than
    :data:`TABLE_COLUMNS`, not two-dimensional), as a message; ``None`` when all fit."""
    for name, ncol in TABLE_COLUMNS.items():
        t = tables.get(name)
        if t is None:
            continue
        if t.ndim != 2 or t.shape[0] == 0 or t.shape[1] < ncol:
            rows, cols = t.shape if t.ndim == 2 else (0, 0)
            return (f"mpc.{name} has {rows} row{'s' * (rows != 1)} and {cols} column{'s' * (cols != 1)}: expected at least one row and "
                    f"{ncol} columns (MATPOWER's {name} table)")
    return None
