"""The warm-start harness: every method's final step and its paired baselines under one option set.

One loop over the test loads: for each, the method's final step (``Method.solve_instance``; by
default the pre-built ACOPF from the method's start with the run's IPOPT options, a start holding
NaN or inf replaced by the flat start and counted; see :mod:`acopfbench.learning.methods.base`) gives one
:class:`~acopfbench.learning.methods.base.InstanceRecord`, and the same load is also solved from each paired
baseline's start (``solver.baselines``: flat and random Gaussian by default; ``default``, IPOPT's
own start, on request) with the same options, so that speed-ups are paired per load.
A failed solve keeps its status.  Where the dataset's topology varies, every solve of a test load,
the baselines' too, is under that load's outage (its ``br_out``, ``gen_out``).
"""

from __future__ import annotations

import logging
import time

import numpy as np
import pandas as pd

from acopfbench.learning.methods.base import (Context, InstanceRecord, Method, Prediction, baseline_start,
                                              outage_of, paired_random_start, solve_columns)
from acopfbench.bench.contract import calling, describe, inputs_only
from acopfbench.core.errors import MethodContractError
from acopfbench.core.progress import Progress, emit_metrics

log = logging.getLogger(__name__)

__all__ = ["evaluate", "paired_random_start"]


def evaluate(method: Method, test: pd.DataFrame, ctx: Context, pred: Prediction,
             baselines: tuple[str, ...] = ("flat", "random"), progress: bool | None = False) -> pd.DataFrame:
    """Per-instance records of ``method`` on ``test`` (one row per test load): the load, the
    method's columns (:meth:`InstanceRecord.columns`), the load's regime (``load_factor``: its total
    over the nominal total; ``n_optima``: the distinct optima labelled at it, -1 where the test frame
    does not say) and each baseline's solve (``<b>_status``,
    ``<b>_success``, ``<b>_objective``, ``<b>_iterations``, ``<b>_time_s``).  Progress: a bar
    when ``progress`` (None: when stderr is a terminal), log lines in any case."""
    nlp = ctx.acopf
    n = len(test)
    per_inf = pred.inference_time_s / max(1, n)
    nominal = float(np.sum(ctx.net.pd)) or 1.0
    rows = []
    t0 = time.perf_counter()
    log.info("evaluate %s on %d test loads (final solve + paired baselines %s)", method.name, n,
             ", ".join(baselines) or "none")
    bar = Progress(n, desc=f"solve {method.name}", unit="load", logger=log, bar=progress)
    seen = test if method.oracle else inputs_only(test)  # what the method's step sees
    for i, (r, mr) in enumerate(bar.iterate(zip(test.itertuples(), seen.itertuples()))):
        base_starts = {b: baseline_start(nlp, b, ctx.seed, r.sample) for b in baselines}
        out = calling(method.name, f"solve_instance (test load {i})", method.solve_instance, i, mr, pred)
        if not isinstance(out, InstanceRecord):
            raise MethodContractError(f"method {describe(method.name)} broke the contract: solve_instance returned "
                                      f"{type(out).__name__} for test load {i}, expected an InstanceRecord")
        rec = {"instance": i, "sample": int(r.sample), "method": method.name, "f_global": float(r.f_global),
               "inference_time_s": per_inf, **out.columns(),
               # the load's total over the nominal total, and its distinct optima (the regime it is in)
               "load_factor": float(np.sum(r.pd)) / nominal, "n_optima": int(getattr(r, "n_optima", -1))}
        for b, st in base_starts.items():
            res = out.reuses(st)
            if res is None:
                res = nlp.solve(r.pd, r.qd, start=st, options=ctx.ipopt_options, outage=outage_of(r))
            rec.update(solve_columns(f"{b}_", res))
        rows.append(rec)
    df = pd.DataFrame(rows)
    dt = time.perf_counter() - t0
    conv = float(df["success"].mean()) if "success" in df and len(df) else float("nan")
    log.info("evaluate %s: %d test loads in %.1f s, converged share %.3f", method.name, n, dt, conv)
    emit_metrics({"time.evaluate_s": dt})
    return df
