"""Comparison starts through the same harness: flat, IPOPT's own default, random, direct regression, oracle, and the
iterative method of Zhang and Zhang (no learning)."""

from __future__ import annotations

import time

import numpy as np
import pandas as pd

from acopfbench.opf.acopf import default_start, flat_start, primal_start, warm_start
from acopfbench.learning.models import MLPRegressor
from acopfbench.core.tolerances import IMPROVEMENT_RTOL
from acopfbench.learning.methods.base import InstanceRecord, Method, Prediction, col, loads_matrix, paired_random_start


class _LoadIndependentStart(Method):
    """A start that is the same for every test load: ``build(acopf)`` once per test set."""

    build = None  # staticmethod(acopf) -> Start

    def predict(self, test: pd.DataFrame) -> Prediction:
        t0 = time.perf_counter()
        st = type(self).build(self.ctx.acopf)
        return Prediction(starts=[st] * len(test), inference_time_s=time.perf_counter() - t0)


class FlatStart(_LoadIndependentStart):
    """MATPOWER-style flat start (:func:`acopfbench.opf.acopf.flat_start`)."""

    name = "flat"
    build = staticmethod(flat_start)


class DefaultStart(_LoadIndependentStart):
    """IPOPT's own default start, every variable at its bounds' midpoint
    (:func:`acopfbench.opf.acopf.default_start`)."""

    name = "default"
    build = staticmethod(default_start)


class RandomStart(Method):
    """Random Gaussian start, the paper's 39-bus comparison (:func:`acopfbench.opf.acopf.random_start`),
    seeded per test load as the paired baseline (:func:`acopfbench.learning.methods.base.paired_random_start`)."""

    name = "random"

    def predict(self, test: pd.DataFrame) -> Prediction:
        t0 = time.perf_counter()
        starts = [paired_random_start(self.ctx.acopf, self.ctx.seed, s) for s in test["sample"]]
        return Prediction(starts=starts, inference_time_s=time.perf_counter() - t0)


class RegressionStart(Method):
    """The paper's "direct regression": an MLP (ReLU) from the load to the labelled (vm, va)."""

    name = "regression"

    def fit(self, train: pd.DataFrame) -> dict:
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

    def predict(self, test: pd.DataFrame) -> Prediction:
        from acopfbench.opf.acopf import NEAR_START_OPTIONS
        nlp = self.ctx.acopf
        starts = []
        for r in test.itertuples():
            st = primal_start(nlp, r.vm, r.va, r.pg, r.qg, kind="label")
            exact = nlp.solve(r.pd, r.qd, start=st, options=self.ctx.ipopt_options)
            if not exact.success:
                starts.append(None)
            elif self.params.get("dual", True):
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

    def predict(self, test: pd.DataFrame) -> Prediction:
        return Prediction(starts=[None] * len(test), inference_time_s=0.0)

    def solve_instance(self, i: int, row, pred: Prediction) -> InstanceRecord:
        nlp = self.ctx.acopf
        lag = self.ctx.lagrangian(self.params.get("variant", "faithful"))
        opts = self.ctx.ipopt_options
        rtol = float(self.params.get("rtol", IMPROVEMENT_RTOL))
        best = nlp.solve(row.pd, row.qd, start="flat", options=opts)
        t, it, rounds = best.solve_time_s, best.iterations, 0
        if not best.success:
            return self._record(best, t, it, 0)
        for rounds in range(1, int(self.params.get("max_rounds", 10)) + 1):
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
