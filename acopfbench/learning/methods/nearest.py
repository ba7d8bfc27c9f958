"""The nearest training label as the start: each test load started at the full primal-dual state of
the training label whose load is nearest.

The distance is Euclidean over the standardised loads (each of pd, qd's entries divided by its
standard deviation over the training set; constant entries left out), so a start costs one
nearest-neighbour lookup.  It is the warm start a method must beat to claim it learned more than a
table of its training labels: where the loads move little (the paper's +-0.5-1 %), the nearest
label is already the optimum's state to within the perturbation.  ``dual: true`` (default): the
label's x, lam_g and lam_x with the warm-start options
(:data:`acopfbench.opf.start.WARM_START_OPTIONS`); ``dual: false``: its primal point with the
near-optimum options (:data:`acopfbench.opf.start.NEAR_START_OPTIONS`).  The label is whatever the
training set holds (global or, at ``local_frac`` > 0, strictly local).
"""

from __future__ import annotations

import time

import numpy as np
import pandas as pd

from acopfbench.core import checks
from acopfbench.data.state import stack_state
from acopfbench.learning.methods.base import Method, Prediction, loads_matrix
from acopfbench.opf.start import NEAR_START_OPTIONS, WARM_START_OPTIONS, Start


def nearest_rows(train_x: np.ndarray, test_x: np.ndarray, block: int = 256) -> np.ndarray:
    """Index of the nearest row of ``train_x`` for every row of ``test_x`` (squared Euclidean,
    computed blockwise as |a|^2 - 2 a.b + |b|^2 so that memory stays (block, n_train))."""
    sq = np.einsum("ij,ij->i", train_x, train_x)
    out = np.empty(len(test_x), dtype=int)
    for s in range(0, len(test_x), block):
        t = test_x[s:s + block]
        d = sq[None, :] - 2.0 * t @ train_x.T
        out[s:s + block] = np.argmin(d, axis=1)
    return out


class NearestNeighbour(Method):
    name = "nearest_neighbour"
    param_defaults = {"dual": True}
    param_checks = {"dual": checks.boolean}

    def fit(self, train: pd.DataFrame) -> dict:
        nlp = self.ctx.acopf
        x = loads_matrix(train)
        sd = x.std(axis=0)
        self.cols = np.flatnonzero(sd > 1e-12 * max(1.0, float(np.abs(x).max(initial=0.0))))
        self.mu, self.sd = x[:, self.cols].mean(axis=0), sd[self.cols]
        self.train_x = (x[:, self.cols] - self.mu) / self.sd
        self.state = stack_state(train, nlp.nx, nlp.ng_constraints)
        self.samples = train["sample"].to_numpy()
        return {"n_train": int(len(x)), "n_inputs_varying": int(len(self.cols))}

    def predict(self, test: pd.DataFrame) -> Prediction:
        t0 = time.perf_counter()
        nlp = self.ctx.acopf
        nx, ng = nlp.nx, nlp.ng_constraints
        test_x = (loads_matrix(test)[:, self.cols] - self.mu) / self.sd
        idx = nearest_rows(self.train_x, test_x)
        starts = []
        for j in idx:
            row = self.state[j]
            if self.params["dual"]:
                starts.append(Start("nearest_neighbour", row[:nx].copy(), lam_g0=row[nx:nx + ng].copy(),
                                    lam_x0=row[nx + ng:].copy(), options=dict(WARM_START_OPTIONS)))
            else:
                starts.append(Start("nearest_neighbour_primal", row[:nx].copy(), options=dict(NEAR_START_OPTIONS)))
        return Prediction(starts=starts, inference_time_s=time.perf_counter() - t0,
                          extra={"nearest_training_sample": self.samples[idx].tolist()})
