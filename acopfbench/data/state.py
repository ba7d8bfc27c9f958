"""The full interior-point state of each label: the primal point ``x`` and both multiplier
vectors (``lam_g`` of the constraints, ``lam_x`` of the variables' bounds) of every solution,
stored beside its (vm, va, pg, qg, lam_p, lam_q) so that a method can learn a primal-dual start
(:class:`acopfbench.learning.methods.regression_pd.RegressionPD`; the oracle study shows that partial
duals hurt, so all of them are kept).

:func:`dual_columns` gives the solutions-table columns (``x``, ``lam_x``, ``lam_g``) of one
solve; :func:`stack_state` reads them back as arrays and says clearly when a dataset predates them.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from acopfbench.core.errors import DatasetError

#: The solutions-table columns holding the full state of a label, in the order of :func:`stack_state`.
STATE_COLUMNS = ("x", "lam_g", "lam_x")


def dual_columns(res) -> dict:
    """``x``, ``lam_x``, ``lam_g`` of a :class:`~acopfbench.opf.acopf.SolveResult` as float arrays
    (NaN-filled when the solve returned none)."""
    out = {}
    for name in STATE_COLUMNS:
        v = getattr(res, name, None)
        out[name] = np.asarray(v, dtype=float).ravel() if v is not None else np.array([np.nan])
    return out


def stack_state(df: pd.DataFrame, nx: int, ng: int, where: str = "training set") -> np.ndarray:
    """(n, nx + ng + nx) array of ``[x, lam_g, lam_x]`` per row of ``df``; :class:`DatasetError`
    when the columns are absent (a dataset labelled before they were stored: rebuild it in a fresh
    ``data.cache_dir``) or their lengths do not match the problem (nx, ng)."""
    missing = [c for c in STATE_COLUMNS if c not in df.columns]
    if missing:
        raise DatasetError(f"{where}: the labels have no column(s) {', '.join(missing)} (the full primal point and "
                           f"multipliers); this dataset was labelled before they were stored: rebuild it in a "
                           f"fresh data.cache_dir")
    sizes = {"x": nx, "lam_g": ng, "lam_x": nx}
    parts = []
    for c in STATE_COLUMNS:
        a = [np.asarray(v, float).ravel() for v in df[c].to_numpy()]
        bad = [i for i, v in enumerate(a) if v.size != sizes[c]]
        if bad:
            raise DatasetError(f"{where}: row {bad[0]} column {c!r} has {a[bad[0]].size} entries, expected {sizes[c]}")
        parts.append(np.stack(a) if a else np.empty((0, sizes[c])))
    return np.hstack(parts)
