"""The nearest-neighbour start: each test load starts IPOPT from the stored solution of the closest
training load (Euclidean distance between loads standardised per column over the training set).

It costs nothing to train and is the baseline a learned warm start must beat.  It reads, of the
training set, the loads and the labels' primal points (``x``, or ``va``, ``vm``, ``pg``, ``qg``) and,
for ``start: primal_dual``, their multipliers (``lam_x``, ``lam_g``); of the test set only the loads.
"""

from __future__ import annotations

import time

import numpy as np
import pandas as pd

from acopfbench.learning.methods.base import Method, Prediction, col, loads_matrix
from acopfbench.opf.start import NEAR_START_OPTIONS, WARM_START_OPTIONS, Start

STARTS = ("primal", "near", "primal_dual")


class NearestNeighbour(Method):
    name = "knn"
    param_defaults = {"k": 1, "start": "primal"}

    def fit(self, train: pd.DataFrame) -> dict:
        k, start = int(self.params["k"]), str(self.params["start"])
        if k < 1 or start not in STARTS:
            from acopfbench.core.errors import ConfigError
            raise ConfigError(f"knn: params k={k} (expected >= 1), start={start!r} "
                              f"(expected one of {', '.join(STARTS)})")
        x = loads_matrix(train)
        self.mean = x.mean(axis=0)
        sd = x.std(axis=0)
        self.scale = np.where(sd > 1e-12, sd, 1.0)
        self.z = (x - self.mean) / self.scale
        nlp = self.ctx.acopf
        if "x" in train:
            self.points = col(train, "x")
        else:
            self.points = np.stack([nlp.pack(r.va, r.vm, r.pg, r.qg) for r in train.itertuples()])
        self.duals = (col(train, "lam_x"), col(train, "lam_g")) if start == "primal_dual" else None
        return {"n_train": int(len(x)), "k": k}

    def neighbours(self, x: np.ndarray) -> np.ndarray:
        """Indices (n, k) of the k closest training loads of each row of ``x``."""
        z = (x - self.mean) / self.scale
        d2 = (z**2).sum(1)[:, None] - 2 * z @ self.z.T + (self.z**2).sum(1)[None, :]
        k = min(int(self.params["k"]), len(self.z))
        return np.argsort(d2, axis=1)[:, :k]

    def predict(self, test: pd.DataFrame) -> Prediction:
        t0 = time.perf_counter()
        idx = self.neighbours(loads_matrix(test))
        starts = [self._start(row) for row in idx]
        return Prediction(starts=starts, inference_time_s=time.perf_counter() - t0, extra={"neighbours": idx})

    def _start(self, nearest: np.ndarray) -> Start:
        x0 = self.points[nearest].mean(axis=0)
        kind = self.params["start"]
        if kind == "primal_dual":
            j = nearest[0]
            return Start(self.name, x0, lam_x0=self.duals[0][j], lam_g0=self.duals[1][j],
                         options=dict(WARM_START_OPTIONS))
        return Start(self.name, x0, options=dict(NEAR_START_OPTIONS) if kind == "near" else {})
