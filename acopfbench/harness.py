"""The warm-start harness: every method's final solve and its paired baselines under one option set.

For each test load the method's start goes to the pre-built ACOPF with the run's IPOPT options
(the start may add the options it asks for, e.g. warm-start ones, recorded per instance); a start
holding NaN or inf never reaches IPOPT: that instance falls back to the flat start and is counted.
The same load is also solved from the flat start and from the random Gaussian start with the
same options, so that speed-ups are paired per load.  A failed solve keeps its status.
"""

from __future__ import annotations

import json
import logging
import time

import numpy as np
import pandas as pd

from .acopf import SolveResult, Start, StartError, flat_start, random_start
from .methods.base import Context, Method, Prediction
from .progress import Progress, emit_metrics

log = logging.getLogger(__name__)


def paired_random_start(nlp, run_seed: int, sample: int) -> Start:
    """The random Gaussian start of a test load: seed ``1_000_003 * run_seed + sample``, the same for
    the ``random`` method and the paired baseline."""
    return random_start(nlp, seed=1_000_003 * run_seed + int(sample))


def _same_start(a: Start, b: Start) -> bool:
    return (a.lam_x0 is None and a.lam_g0 is None and not a.options and b.lam_x0 is None and b.lam_g0 is None
            and not b.options and np.array_equal(a.x0, b.x0))


def _solve_record(prefix: str, res: SolveResult) -> dict:
    return {f"{prefix}status": res.status, f"{prefix}success": bool(res.success),
            f"{prefix}objective": res.objective if res.success else np.nan,
            f"{prefix}iterations": res.iterations, f"{prefix}time_s": res.solve_time_s}


def evaluate(method: Method, test: pd.DataFrame, ctx: Context, pred: Prediction,
             baselines: tuple[str, ...] = ("flat", "random"), progress: bool | None = False) -> pd.DataFrame:
    """Per-instance records of ``method`` on ``test`` (one row per test load).  Progress: a bar
    when ``progress`` (None: when stderr is a terminal), log lines in any case."""
    nlp = ctx.acopf
    n = len(test)
    per_inf = pred.inference_time_s / max(1, n)
    rows = []
    t0 = time.perf_counter()
    log.info("evaluate %s on %d test loads (final solve + paired baselines %s)", method.name, n,
             ", ".join(baselines) or "none")
    bar = Progress(n, desc=f"solve {method.name}", unit="load", logger=log, bar=progress)
    for i, r in enumerate(bar.iterate(test.itertuples())):
        base_starts = {b: flat_start(nlp) if b == "flat" else paired_random_start(nlp, ctx.seed, r.sample)
                       for b in baselines}
        own = None  # (start, result) of the method's final solve, reused by an identical baseline
        rec = {"instance": i, "sample": int(r.sample), "method": method.name, "f_global": float(r.f_global),
               "inference_time_s": per_inf, "fallback": False}
        if not method.uses_ipopt:
            rec.update(method.solve_instance(i, r, pred))
        elif hasattr(method, "solve_instance"):
            out = method.solve_instance(i, r, pred)
            res = out.pop("result")
            rec.update(_solve_record("", res))
            rec["time_s"] = out.pop("ipopt_time_s")
            rec["iterations"] = out.pop("ipopt_iterations")
            rec.update(out)
            rec["start_kind"] = "flat"
        else:
            st = pred.starts[i]
            if st is not None:
                try:
                    nlp.check_start(st)
                except StartError:
                    st = None
            if st is None:
                st = flat_start(nlp)
                rec["fallback"] = True
            res = nlp.solve(r.pd, r.qd, start=st, options=ctx.ipopt_options)
            own = (st, res)
            rec.update(_solve_record("", res))
            rec["start_kind"] = st.kind
            rec["start_options"] = json.dumps(st.options, sort_keys=True)
        for b, st in base_starts.items():
            if own is not None and _same_start(st, own[0]):
                res = own[1]  # the same start and options: IPOPT would repeat the same solve
            else:
                res = nlp.solve(r.pd, r.qd, start=st, options=ctx.ipopt_options)
            rec.update(_solve_record(f"{b}_", res))
        rows.append(rec)
    df = pd.DataFrame(rows)
    dt = time.perf_counter() - t0
    conv = float(df["success"].mean()) if "success" in df and len(df) else float("nan")
    log.info("evaluate %s: %d test loads in %.1f s, converged share %.3f", method.name, n, dt, conv)
    emit_metrics({"time.evaluate_s": dt})
    return df
