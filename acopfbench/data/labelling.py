"""Labelling load samples: every solution branch continued to each load, the label guard and the
certificate (run in the worker processes of a build).

See :mod:`acopfbench.data.dataset` for the pipeline; this module holds steps 2 and 3:
:func:`sample_loads` (the load sampler) and :func:`label_samples` (the branches tracked by
continuation, their statuses, the global label, the SOC certificate); the second network's
targets are :mod:`acopfbench.data.targets`'s.

Where the spec's topology varies (``data/topology=n-1``, :mod:`acopfbench.data.topology`), each
sample is labelled on its own network: every solve of sample ``k`` is the ACOPF with its
:class:`~acopfbench.grid.outage.Outage` (one NLP with the statuses as parameters, built once per
process: :class:`~acopfbench.opf.acopf.ACOPF` ``outages=True``; the nominal branches, found on
the intact network, are its starts), its certificate is the relaxation of the network without the
element (:func:`~acopfbench.grid.outage.without`, built once per outage and process), and its row
records ``br_out``, ``gen_out``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from acopfbench.opf.acopf import ACOPF, SolveResult
from acopfbench.opf.start import primal_start, warm_start
from acopfbench.discovery.search import same_point
from acopfbench.data.state import dual_columns
from acopfbench.grid.network import Network
from acopfbench.grid.outage import Outage, without
from acopfbench.core.tolerances import CERTIFIED_GAP, SAME_POINT_OBJ_RTOL
from acopfbench.data.spec import LEGACY_CERTIFICATE, DatasetSpec




# ------------------------------------------------------------------------------------------------
# sampling
# ------------------------------------------------------------------------------------------------

def sample_loads(net: Network, indices, variation: float, seed: int):
    """Loads (pd, qd), each (len(indices), n_bus) p.u., of the given sample indices under the
    paper's sampler (``uniform_per_bus``, :mod:`acopfbench.data.samplers`); a dataset draws with its
    spec's sampler (:meth:`DatasetSpec.loads`)."""
    from acopfbench.data.samplers import UniformPerBus
    if not (0 <= variation < 1):
        raise ValueError(f"load variation must be in [0, 1), got {variation}")
    return UniformPerBus(variation=variation).draw(net.pd, net.qd, indices, seed)


# ------------------------------------------------------------------------------------------------
# per-process models
# ------------------------------------------------------------------------------------------------

@dataclass
class Branch:
    """A solution branch at nominal load (the start of its continuation)."""

    index: int
    objective: float
    found_by: str
    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray


_CONTEXT: dict = {}


def spec_acopf(spec: DatasetSpec) -> ACOPF:
    """The ACOPF of the spec's network, solving with ``spec.acopf_options`` unless a call overrides them."""
    return ACOPF(spec.net, options=spec.acopf_options)


def _context(spec: DatasetSpec):
    """Per-process models, built once per dataset key and reused for every shard: the ACOPF (with
    outage parameters where the topology varies) and the certificate's relaxation of each network
    met (the intact one, or one per outage, :func:`relaxation`)."""
    key = spec.key()
    ctx = _CONTEXT.get(key)
    if ctx is None:
        varies = spec.sample_topology.varies
        ctx = {"acopf": ACOPF(spec.net, options=spec.acopf_options, outages=True) if varies else spec_acopf(spec),
               "lag": {}, "relaxations": {}}
        _CONTEXT.clear()
        _CONTEXT[key] = ctx
    return ctx


def relaxation(ctx: dict, spec: DatasetSpec, outage: Outage | None = None):
    """The certificate's relaxation of the network under ``outage`` (the spec's own where None or
    empty): :class:`~acopfbench.certify.relaxation.SOCRelaxation` for the legacy bound, else the
    :class:`~acopfbench.certify.certificate.Certifier`'s relaxation of the spec's kind; built on first
    use per outage (the network without the element, :func:`without`), then kept in ``ctx``."""
    o = outage if outage is not None and not outage.none else Outage()
    rel = ctx["relaxations"].get(o)
    if rel is None:
        net = without(spec.net, o)
        kind = spec.certificate_kind
        if kind == LEGACY_CERTIFICATE:
            from acopfbench.certify.relaxation import SOCRelaxation
            rel = SOCRelaxation(net)
        else:
            from acopfbench.certify.certificate import Certifier
            rel = Certifier(net, kinds=(kind,)).relaxation(kind)
        ctx["relaxations"][o] = rel
    return rel


# ------------------------------------------------------------------------------------------------
# labelling
# ------------------------------------------------------------------------------------------------

def _track(nlp: ACOPF, branch: Branch, pd, qd, spec: DatasetSpec, outage: Outage | None = None
           ) -> tuple[SolveResult, str]:
    """Continue ``branch`` to the load (pd, qd) (under ``outage``): primal-dual warm start from its
    nominal optimum, then a primal start at its nominal voltages."""
    res = nlp.solve(pd, qd, start=warm_start(None, spec.warm_options, kind="continuation",
                                             x=branch.x, lam_x=branch.lam_x, lam_g=branch.lam_g), outage=outage)
    if res.success:
        return res, "warm"
    va, vm, _, _ = nlp.unpack(branch.x)
    res = nlp.solve(pd, qd, start=primal_start(nlp, vm, va, pd=pd, qd=qd, kind="continuation_primal"),
                    outage=outage)
    return res, "primal"


def _nearest_nominal(objective: float, branches: list[Branch]) -> set[int]:
    """Positions of the nominal branches whose objective is nearest to ``objective`` (ties within
    the discovery's tolerance all count)."""
    d = np.array([abs(objective - br.objective) for br in branches])
    return {j for j in range(len(branches)) if d[j] <= d.min() + SAME_POINT_OBJ_RTOL * max(1.0, abs(objective))}


def landed_on(b: int, tries: list[tuple[SolveResult, str]], branches: list[Branch]) -> int | None:
    """The label guard: the branch ``j != b`` whose KKT point the retry of branch ``b`` (any
    attempt but the primal-dual continuation ``"warm"``: the primal start at its nominal voltages,
    the flat start of the nominal global branch) reached instead of its own, or None.

    The solution belongs to branch ``j`` when its objective is nearer to branch ``j``'s nominal
    objective than to ``b``'s, or when it is the same point (objective and voltages,
    :func:`~acopfbench.discovery.search.same_point`) as branch ``j``'s own continuation at this sample;
    that continuation counts only when it succeeded and its objective is nearest to ``j``'s."""
    res = tries[b][0]
    near = _nearest_nominal(res.objective, branches)
    if b not in near:
        return min(near)
    for j, (other, o_attempt) in enumerate(tries):
        if (j != b and o_attempt == "warm" and other.success and j in _nearest_nominal(other.objective, branches)
                and same_point(res, other)):
            return j
    return None


def _solve_branches(nlp: ACOPF, branches: list[Branch], pd_, qd_, spec: DatasetSpec,
                    outage: Outage | None = None) -> list[tuple[SolveResult, str]]:
    """Every branch continued to the load (pd_, qd_) (under ``outage``): (result, attempt) per
    branch; the nominal global branch falls back to the flat start."""
    tries: list[tuple[SolveResult, str]] = []
    for br in branches:
        res, attempt = _track(nlp, br, pd_, qd_, spec, outage)
        if br.index == 0 and not res.success and not spec.every_start:  # from every start, the flat start is one
            res, attempt = nlp.solve(pd_, qd_, start="flat", outage=outage), "flat"
        tries.append((res, attempt))
    return tries


#: ``ipopt_status`` of a start not run because the sample's relaxation was proved infeasible first
#: (labelling from every start with a rigorous certificate: no start can reach a feasible point).
NOT_RUN_INFEASIBLE = "Not_Run_Relaxation_Infeasible"


def not_run(nlp: ACOPF, pd_, qd_, start: str, outage: Outage | None = None) -> SolveResult:
    """The record of a start that was not run (:data:`NOT_RUN_INFEASIBLE`): no point, NaN arrays."""
    return nlp.not_solved(pd_, qd_, NOT_RUN_INFEASIBLE, start, outage)


def extra_starts(spec: DatasetSpec, nlp: ACOPF, k: int) -> list[tuple[str, object]]:
    """The starts besides the nominal optima's continuations that label sample ``k`` when the spec
    labels from every start: the flat start and ``spec.random_starts`` random starts, each drawn
    from ``(seed, k, i)`` alone (so shards and workers never change them)."""
    from acopfbench.opf.start import random_start
    out: list[tuple[str, object]] = [("flat", "flat")]
    for i in range(spec.random_starts or 0):
        seed = int(np.random.default_rng([int(spec.seed), int(k), 7919, i]).integers(2 ** 31 - 1))
        out.append((f"random{i}", random_start(nlp, seed)))
    return out


def _branch_statuses(tries: list[tuple[SolveResult, str]], branches: list[Branch]) -> list[tuple[SolveResult, str, str]]:
    """(result, attempt, status) per branch: ``ok``, ``failed``, ``landed_on_branch_<j>`` (the
    label guard, :func:`landed_on`) or ``merged_with_<j>`` (the same point as cheaper branch j).
    Rows past the nominal branches (the extra starts of :func:`extra_starts`) have no branch of
    their own to land off: they are ``ok`` unless an earlier row holds the same point."""
    results: list[tuple[SolveResult, str, str]] = []
    for b, (res, attempt) in enumerate(tries):
        status = "ok" if res.success else "failed"
        if res.success:
            j = landed_on(b, tries, branches) if attempt != "warm" and b < len(branches) else None
            if j is not None:
                status = f"landed_on_branch_{j}"
            else:
                for j, (other, _, ost) in enumerate(results):
                    if ost == "ok" and same_point(res, other):
                        status = f"merged_with_{j}"
                        break
        results.append((res, attempt, status))
    return results


def _bound(ctx: dict, spec: DatasetSpec, pd_, qd_, outage: Outage | None = None) -> tuple[float, str, float, bool]:
    """(lower bound or NaN, solver status, seconds, proved infeasible) of the sample's relaxation, on
    the sample's own network (``outage`` taken out: :func:`relaxation`)."""
    kind = spec.certificate_kind
    if kind == LEGACY_CERTIFICATE:
        rel = relaxation(ctx, spec, outage).solve(pd_, qd_)
        return (rel.lower_bound if rel.success else np.nan), rel.status, rel.solve_time_s, False  # IPOPT's: no proof
    res = relaxation(ctx, spec, outage).solve(pd_, qd_)
    status = res.status + ("; bound above the cost ceiling: infeasible" if res.infeasible_by == "bound" else "")
    return ((res.lower_bound if res.success else np.nan), status, res.solve_time_s + res.verify_time_s,
            bool(res.infeasible))


def _certificate(ctx: dict, spec: DatasetSpec, pd_, qd_, f_global: float, bound=None,
                 outage: Outage | None = None) -> dict:
    """The certificate columns of one sample: ``lower_bound`` ($/h, NaN when none was obtained),
    ``gap = (f_global - lower_bound) / f_global``, ``certified`` (gap <= CERTIFIED_GAP),
    ``cert_relaxation`` (soc, sdp, or soc_ipopt for the legacy bound), ``cert_rigorous``,
    ``cert_status`` (the solver's status) and ``cert_time_s`` (solve, plus the exact proof for
    a rigorous bound).  The legacy bound also keeps its historical ``soc_status``, ``soc_time_s``.
    ``bound``: :func:`_bound`'s result where it was solved already."""
    kind = spec.certificate_kind
    lb, status, t, infeasible = bound if bound is not None else _bound(ctx, spec, pd_, qd_, outage)
    gap = (f_global - lb) / f_global if np.isfinite(f_global) and np.isfinite(lb) else np.nan
    out = {"lower_bound": lb, "gap": gap, "certified": bool(np.isfinite(gap) and gap <= CERTIFIED_GAP),
           "cert_relaxation": kind, "cert_rigorous": kind != LEGACY_CERTIFICATE, "cert_status": status,
           "cert_time_s": t}
    if kind == LEGACY_CERTIFICATE:
        out.update(soc_status=status, soc_time_s=t)
    if spec.every_start:
        out["_infeasible"] = infeasible  # read by _sample_row, not a column
    return out


def _sample_row(ctx: dict, spec: DatasetSpec, k, pd_, qd_, results, have_global: bool, g_branch: int,
                n_ok: int, bound=None, outage: Outage | None = None) -> dict:
    """The samples-table row of sample ``k``, with its certificate when the spec asks for one.
    Labelled from every start, it also has ``n_optima`` (the distinct optima found) and ``status``:
    ``ok`` (an optimum found), ``infeasible`` (none, and the relaxation is proved infeasible, so the
    ACOPF has no solution at this load) or ``failed`` (none, and no such proof).  Where the topology
    varies, ``br_out`` and ``gen_out``: the internal indices of the branch and generator out (-1: none)."""
    f_global = results[g_branch][0].objective if have_global else np.nan
    srow = {"sample": int(k), "pd": pd_, "qd": qd_, "n_ok": n_ok, "global_branch": g_branch,
            "f_global": f_global}
    if outage is not None:
        srow.update(br_out=int(outage.branch), gen_out=int(outage.gen))
    if spec.certificate_kind:
        srow.update(_certificate(ctx, spec, pd_, qd_, f_global, bound, outage))
    if spec.every_start:
        srow["n_optima"] = n_ok
        srow["status"] = "ok" if n_ok else ("infeasible" if srow.pop("_infeasible", False) else "failed")
    srow.pop("_infeasible", None)
    return srow


def _solution_row(k, b: int, res: SolveResult, attempt: str, status: str, have_global: bool, g_branch: int,
                  srow: dict | None = None) -> dict:
    """The solutions-table row of branch ``b`` at sample ``k``.  With the sample's certificate
    (``srow``) a successful solution also gets the two bounds on its suboptimality
    ``(objective - f*) / objective`` (``f*`` the global optimum, which lies in
    ``[lower_bound, f_global]``): at most ``bound_gap = (objective - lower_bound) / objective``
    (for the global label, the sample's ``gap``) and at least ``suboptimality_at_least =
    (objective - f_global) / objective`` (> 0 for a local label: it is proven suboptimal, the global
    label being a feasible point to IPOPT's tolerance)."""
    row = {
        "sample": int(k), "branch": b, "status": status, "ipopt_status": res.status,
        "success": bool(res.success), "attempt": attempt,
        "label": ("global" if b == g_branch else "local") if status == "ok" and have_global else "none",
        "objective": res.objective, "iterations": res.iterations, "solve_time_s": res.solve_time_s,
        "max_violation": res.max_violation,
        "vm": res.vm, "va": res.va, "pg": res.pg, "qg": res.qg, "lam_p": res.lam_p, "lam_q": res.lam_q,
        **dual_columns(res),
    }
    if srow is not None and "lower_bound" in srow:
        ok = status == "ok" and np.isfinite(res.objective)
        f, lb, fg = res.objective, srow["lower_bound"], srow["f_global"]
        row["bound_gap"] = (f - lb) / f if ok and np.isfinite(lb) else np.nan
        row["suboptimality_at_least"] = (f - fg) / f if ok and np.isfinite(fg) else np.nan
    return row


def certificate_first(spec: DatasetSpec) -> bool:
    """Labelling from every start with a rigorous certificate: the relaxation is solved before any
    start, and a load it proves infeasible runs none (each start's row says
    :data:`NOT_RUN_INFEASIBLE`): at 1354 buses a start that fails on such a load costs 3-19 s
    against the SOC proof's 0.7 s (README "Load samplers")."""
    return spec.every_start and bool(spec.certificate_kind) and spec.certificate_kind != LEGACY_CERTIFICATE


def label_samples(spec: DatasetSpec, branches: list[Branch], indices) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Label the samples ``indices``: (samples table, solutions table), see :mod:`acopfbench.data.dataset`.

    Branch statuses: ``ok``; ``failed`` (IPOPT's status in ``ipopt_status``); ``merged_with_<j>``
    (the same point as the cheaper branch ``j``: the branch vanished); ``landed_on_branch_<j>``
    (a retry reached branch ``j``'s point, see :func:`landed_on`).  From every start
    (``spec.random_starts`` set), rows ``n_nominal``, ``n_nominal + 1``, ... follow the nominal
    branches, one per extra start (:func:`extra_starts`; ``attempt`` ``flat``, ``random<i>``).
    Where the topology varies, each sample is solved and certified under its outage (module docstring)."""
    ctx = _context(spec)
    nlp: ACOPF = ctx["acopf"]
    pds, qds = spec.loads(indices)
    varies = spec.sample_topology.varies
    outs = spec.sample_topology.outages(spec.net, indices, spec.seed, spec.eligible) if varies else None
    sample_rows, sol_rows = [], []
    first = certificate_first(spec)
    for r, (k, pd_, qd_) in enumerate(zip(np.atleast_1d(indices), pds, qds)):
        o = outs[r] if varies else None
        bound = _bound(ctx, spec, pd_, qd_, o) if first else None
        if bound is not None and bound[3]:  # proved infeasible: no start is run, each one recorded
            tries = [(not_run(nlp, pd_, qd_, "continuation", o), "warm") for _ in branches]
            tries += [(not_run(nlp, pd_, qd_, name, o), name) for name, _ in extra_starts(spec, nlp, k)]
        else:
            tries = _solve_branches(nlp, branches, pd_, qd_, spec, o)
            if spec.every_start:
                tries += [(nlp.solve(pd_, qd_, start=start, outage=o), name)
                          for name, start in extra_starts(spec, nlp, k)]
        results = _branch_statuses(tries, branches)
        ok = [(b, r) for b, (r, _, st) in enumerate(results) if st == "ok"]
        # by continuation alone, a sample has a global label only where the nominal global branch
        # reached its own optimum; from every start, the best optimum any start found
        have_global = bool(ok) and (spec.every_start or results[0][2] == "ok")
        g_branch = min(ok, key=lambda t: t[1].objective)[0] if have_global else -1
        srow = _sample_row(ctx, spec, k, pd_, qd_, results, have_global, g_branch, len(ok), bound, o)
        sample_rows.append(srow)
        for b, (res, attempt, status) in enumerate(results):
            sol_rows.append(_solution_row(k, b, res, attempt, status, have_global, g_branch, srow))
    return frame(sample_rows), frame(sol_rows)


def frame(rows: list[dict]) -> pd.DataFrame:
    """A table of ``rows``, array cells as float arrays."""
    df = pd.DataFrame(rows)
    for c in df.columns:
        if len(df) and isinstance(df[c].iloc[0], np.ndarray):
            df[c] = [np.asarray(v, dtype=float) for v in df[c]]
    return df
