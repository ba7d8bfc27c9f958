"""Comparison starts through the same harness: flat, IPOPT's own default, random, direct regression, oracle, and the
iterative method of Zhang and Zhang (no learning)."""

from __future__ import annotations

import time
from functools import partial

import numpy as np
import pandas as pd

from acopfbench.core import checks
from acopfbench.opf.start import default_start, flat_start, primal_start, warm_start
from acopfbench.core.tolerances import IMPROVEMENT_RTOL
from acopfbench.learning.methods.base import (InstanceRecord, Method, Prediction, col, loads_matrix, outage_of,
                                              paired_random_start)
from acopfbench.learning.methods.lagrangian import check_variant


class _LoadIndependentStart(Method):
    """A start that is the same for every test load: ``build(acopf)`` once per test set."""

    build = None  # staticmethod(acopf) -> Start
    param_defaults: dict = {}
    topology_agnostic = True  # the same start for every load, solved under each load's outage

    def predict(self, test: pd.DataFrame) -> Prediction:
        t0 = time.perf_counter()
        st = type(self).build(self.ctx.acopf)
        return Prediction(starts=[st] * len(test), inference_time_s=time.perf_counter() - t0)


class FlatStart(_LoadIndependentStart):
    """MATPOWER-style flat start (:func:`acopfbench.opf.start.flat_start`)."""

    name = "flat"
    build = staticmethod(flat_start)


class DefaultStart(_LoadIndependentStart):
    """IPOPT's own default start, every variable at its bounds' midpoint
    (:func:`acopfbench.opf.start.default_start`)."""

    name = "default"
    build = staticmethod(default_start)


class RandomStart(Method):
    """Random Gaussian start, the paper's 39-bus comparison (:func:`acopfbench.opf.start.random_start`),
    seeded per test load as the paired baseline (:func:`acopfbench.learning.methods.base.paired_random_start`)."""

    name = "random"
    param_defaults: dict = {}
    topology_agnostic = True  # a start drawn per load, not learned

    def predict(self, test: pd.DataFrame) -> Prediction:
        t0 = time.perf_counter()
        starts = [paired_random_start(self.ctx.acopf, self.ctx.seed, s) for s in test["sample"]]
        return Prediction(starts=starts, inference_time_s=time.perf_counter() - t0)


class RegressionStart(Method):
    """The paper's "direct regression": an MLP (ReLU) from the load to the labelled (vm, va)."""

    name = "regression"
    param_defaults: dict = {}

    def fit(self, train: pd.DataFrame) -> dict:
        from acopfbench.learning.models import MLPRegressor
        x = loads_matrix(train)
        y = np.hstack([col(train, "vm"), col(train, "va")])
        nn = MLPRegressor(self.ctx.train, name=self.curve_prefix + "nn")
        h = nn.fit(x, y)
        self.models = {"nn": nn}
        self.training_info = {"n_train": int(len(x)), "val_loss": h.best_val_loss,
                              "curves": {"nn": h}}
        return self.training_info

    def predict(self, test: pd.DataFrame) -> Prediction:
        nb = self.ctx.net.n_bus
        x = loads_matrix(test)
        t0 = time.perf_counter()
        y = self.models["nn"].predict(x)
        t_inf = time.perf_counter() - t0
        starts = [self.start_from_voltages(y[i, :nb], y[i, nb:], r.pd, r.qd, kind=self.name)
                  for i, r in enumerate(test.itertuples())]
        return Prediction(starts=starts, inference_time_s=t_inf)


class OracleStart(Method):
    """The exact global solution of each test load as start: the speed limit of any learned start.

    ``dual: true`` (default) passes the exact multipliers too (primal-dual warm start with
    ``warm_start_init_point``); ``dual: false`` the primal point with the near-optimum options.
    The exact point is obtained by re-solving the test load from its global label (not timed:
    an oracle is free by definition)."""

    name = "oracle"
    oracle = True  # reads the test labels and re-solves each test load in predict
    topology_agnostic = True  # each load's own label, re-solved under its own outage
    param_defaults = {"dual": True}
    param_checks = {"dual": checks.boolean}

    def predict(self, test: pd.DataFrame) -> Prediction:
        from acopfbench.opf.start import NEAR_START_OPTIONS
        nlp = self.ctx.acopf
        starts = []
        for r in test.itertuples():
            st = primal_start(nlp, r.vm, r.va, r.pg, r.qg, kind="label")
            exact = nlp.solve(r.pd, r.qd, start=st, options=self.ctx.ipopt_options, outage=outage_of(r))
            if not exact.success:
                starts.append(None)
            elif self.params["dual"]:
                starts.append(warm_start(exact, kind="oracle"))
            else:
                starts.append(primal_start(nlp, exact.vm, exact.va, exact.pg, exact.qg, kind="oracle_primal",
                                           options=NEAR_START_OPTIONS))
        return Prediction(starts=starts, inference_time_s=0.0)


class IterativeMethod(Method):
    """Zhang and Zhang's iterative method, no learning: solve the ACOPF from ``init`` (flat), then
    repeatedly solve the partial Lagrangian at the current multipliers and the ACOPF from its
    minimiser, while the cost falls (by more than ``rtol``), at most ``max_rounds`` rounds.
    Its time and iterations are the sums over all solves (ACOPF and Lagrangian)."""

    name = "iterative"
    param_defaults = {"variant": "faithful", "max_rounds": 10, "rtol": IMPROVEMENT_RTOL}
    param_checks = {"variant": check_variant, "max_rounds": partial(checks.integer, lo=1),
                    "rtol": partial(checks.number, lo=0, lo_open=True)}

    def predict(self, test: pd.DataFrame) -> Prediction:
        return Prediction(starts=[None] * len(test), inference_time_s=0.0)

    def solve_instance(self, i: int, row, pred: Prediction) -> InstanceRecord:
        nlp = self.ctx.acopf
        lag = self.ctx.lagrangian(self.params["variant"])
        opts = self.ctx.ipopt_options
        rtol = float(self.params["rtol"])
        best = nlp.solve(row.pd, row.qd, start="flat", options=opts)
        t, it, rounds = best.solve_time_s, best.iterations, 0
        if not best.success:
            return self._record(best, t, it, 0)
        for rounds in range(1, int(self.params["max_rounds"]) + 1):
            lr = lag.solve(best.lam_p, best.lam_q, row.pd, row.qd)
            t += lr.solve_time_s
            it += lr.iterations
            if not lr.success:
                break
            nxt = nlp.solve(row.pd, row.qd, start=primal_start(nlp, lr.vm, lr.va, pd=row.pd, qd=row.qd), options=opts)
            t += nxt.solve_time_s
            it += nxt.iterations
            if not (nxt.success and nxt.objective < best.objective * (1 - rtol)):
                break
            best = nxt
        return self._record(best, t, it, rounds)

    @staticmethod
    def _record(best, time_s: float, iterations: int, rounds: int) -> InstanceRecord:
        """The best solve, charged the time and iterations of every solve (its start: flat, then
        Lagrangian minimisers; no single start a baseline could share)."""
        return InstanceRecord(result=best, time_s=time_s, iterations=iterations, start_kind="flat",
                              extra={"rounds": rounds})
