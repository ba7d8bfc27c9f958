"""The partial-Lagrangian targets of a dataset (the paper's second network's labels): the minimiser
of L_mu at each successful solution's own multipliers, from the variant's fixed start
(``data.lagrangian_solve=flat``) or by continuation from per-branch anchors (``continuation``).
Moved out of :mod:`acopfbench.data.labelling`, which labels the ACOPF itself.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from acopfbench.data.labelling import Branch, _branch_statuses, _context, _solve_branches, frame
from acopfbench.data.spec import ANCHOR_RTOL, ANCHOR_SAMPLES, DatasetSpec
from acopfbench.opf.acopf import ACOPF
from acopfbench.opf.start import warm_start


def lagrangian_anchors(spec: DatasetSpec, branches: list[Branch], lag) -> dict[int, list]:
    """The anchors of the continuation solve, per branch position: the flat-start minimisers of
    L_mu at the branch's nominal multipliers and at its multipliers of the first
    :data:`ANCHOR_SAMPLES` samples (where the branch is ``ok``), keeping a candidate only when
    continuation from the anchors already kept does not reach its L_mu (within
    :data:`ANCHOR_RTOL`): one anchor per basin that the flat start finds nearby."""
    ctx = _context(spec)
    nlp: ACOPF = ctx["acopf"]
    net = spec.net
    cands: dict[int, list] = {b: [] for b in range(len(branches))}
    for b, br in enumerate(branches):
        r = nlp.solve(net.pd, net.qd, start=warm_start(None, spec.warm_options, kind="continuation",
                                                        x=br.x, lam_x=br.lam_x, lam_g=br.lam_g))
        if r.success:
            cands[b].append((r.lam_p, r.lam_q, net.pd, net.qd))
    idx = np.arange(ANCHOR_SAMPLES)
    pds, qds = spec.loads(idx)
    for pd_, qd_ in zip(pds, qds):
        for b, (res, _, status) in enumerate(_branch_statuses(_solve_branches(nlp, branches, pd_, qd_, spec), branches)):
            if status == "ok":
                cands[b].append((res.lam_p, res.lam_q, pd_, qd_))
    anchors: dict[int, list] = {}
    for b, cs in cands.items():
        kept = []
        for mu_p, mu_q, pd_, qd_ in cs:
            c = lag.solve(mu_p, mu_q, pd_, qd_)
            if not c.success:
                continue
            reach = [lag.solve(mu_p, mu_q, pd_, qd_, warm=a) for a in kept]
            if not any(t.success and t.value <= c.value + ANCHOR_RTOL * max(1.0, abs(c.value)) for t in reach):
                kept.append(c)
        anchors[b] = kept
    return anchors


def continued_minimiser(lag, anchors: list, mu_p, mu_q, pd_, qd_):
    """The continuation solve of one target: from every anchor (primal-dual warm start), the
    successful minimiser of lowest L_mu; the flat-start solve where none succeeds (or there is
    no anchor).  Returns (result, start label: ``anchor<i>`` or ``flat``) with the iterations and
    IPOPT times of every solve made summed into the result."""
    tries = [lag.solve(mu_p, mu_q, pd_, qd_, warm=a) for a in anchors]
    ok = [i for i, t in enumerate(tries) if t.success]
    if ok:
        i = min(ok, key=lambda j: tries[j].value)
        best, label = tries[i], f"anchor{i}"
    else:
        best, label = lag.solve(mu_p, mu_q, pd_, qd_), "flat"
        tries.append(best)
    best.iterations = sum(t.iterations for t in tries)
    best.solve_time_s = float(sum(t.solve_time_s for t in tries))
    return best, label


def lagrangian_targets(spec: DatasetSpec, solutions: pd.DataFrame, samples: pd.DataFrame, variant: str,
                       branches: list[Branch] | None = None) -> pd.DataFrame:
    """The partial-Lagrangian minimiser (variant ``variant``) at each successful solution's own
    multipliers: one row per (sample, branch) of ``solutions``, columns ``lag_<variant>_*``; a row
    whose solution failed is kept with status ``not_solved`` and NaN arrays.

    ``spec.lagrangian_solve``: ``flat``, every minimiser from the variant's fixed start; or
    ``continuation`` (needs ``branches``): from the branch's anchors (:func:`lagrangian_anchors`,
    :func:`continued_minimiser`).  ``lag_<variant>_start`` records which start gave each target;
    iterations and times are those of every solve the target took."""
    from acopfbench.opf.lagrangian import make_lagrangian
    ctx = _context(spec)
    if variant not in ctx["lag"]:
        ctx["lag"][variant] = make_lagrangian(spec.net, variant)
    lag = ctx["lag"][variant]
    cont = spec.lagrangian_solve == "continuation"
    if cont:
        if branches is None:
            raise ValueError("data.lagrangian_solve=continuation: lagrangian_targets needs the nominal branches")
        if variant not in ctx.setdefault("anchors", {}):
            ctx["anchors"][variant] = lagrangian_anchors(spec, branches, lag)
        anchors = ctx["anchors"][variant]
    loads = samples.set_index("sample")
    v = variant
    rows = []
    for r in solutions.itertuples():
        row = {"sample": int(r.sample), "branch": int(r.branch)}
        if r.status == "ok":
            pd_, qd_ = loads.at[r.sample, "pd"], loads.at[r.sample, "qd"]
            if cont:
                lr, start = continued_minimiser(lag, anchors.get(int(r.branch), []), r.lam_p, r.lam_q, pd_, qd_)
            else:
                lr = lag.solve(r.lam_p, r.lam_q, pd_, qd_)
                start = lr.start
            row.update({f"lag_{v}_status": lr.status, f"lag_{v}_success": bool(lr.success),
                        f"lag_{v}_iterations": lr.iterations, f"lag_{v}_time_s": lr.solve_time_s,
                        f"lag_{v}_start": start,
                        f"lag_{v}_vm": lr.vm, f"lag_{v}_va": lr.va, f"lag_{v}_pg": lr.pg, f"lag_{v}_qg": lr.qg})
        else:
            nanv, nang = np.full(spec.net.n_bus, np.nan), np.full(spec.net.n_gen, np.nan)
            row.update({f"lag_{v}_status": "not_solved", f"lag_{v}_success": False, f"lag_{v}_iterations": -1,
                        f"lag_{v}_time_s": np.nan, f"lag_{v}_start": "",
                        f"lag_{v}_vm": nanv, f"lag_{v}_va": nanv,
                        f"lag_{v}_pg": nang, f"lag_{v}_qg": nang})
        rows.append(row)
    return frame(rows)
