"""Regression of the full interior-point state: load -> (x, lam_g, lam_x), a primal-dual warm start.

The labels' full primal point ``x`` and both multiplier vectors (the constraints' ``lam_g`` and the
bounds' ``lam_x``, stored with every label by :mod:`acopfbench.data.state`) are predicted from the load
(pd, qd) and handed to IPOPT with ``warm_start_init_point`` (``dual: true``, the default); the
oracle study (Taheri and Molzahn) shows that partial duals hurt, so none is left out.
``dual: false`` predicts the primal point only and starts IPOPT with the near-optimum options.

``regressor``: ``ridge`` (default) standardises the loads, keeps their first ``n_components``
principal components (all when None) and fits a ridge regression to the standardised outputs, its
penalty ``alpha`` (relative to the largest squared singular value) chosen on a validation split
among :data:`ALPHA_GRID` unless given; ``mlp`` trains the suite's MLP (``model`` group).  With few
training loads and a narrow load range the state is close to linear in the load, where the ridge
model is both more accurate and cheaper than an MLP.

``start_options`` names the IPOPT options of the start (:data:`START_PRESETS`): ``tuned`` (the
default, measured in ``benchmarks/bench_scale.py``), ``warm`` (the suite's
:data:`~acopfbench.opf.start.WARM_START_OPTIONS`), ``near`` (primal only) or ``default`` (none).
"""

from __future__ import annotations

import time
from functools import partial

import numpy as np
import pandas as pd

from acopfbench.core import checks
from acopfbench.opf.start import NEAR_START_OPTIONS, WARM_START_OPTIONS, Start
from acopfbench.data.state import stack_state
from acopfbench.learning.methods.base import Method, Prediction, loads_matrix

#: Relative ridge penalties tried on the validation split (times the largest squared singular value).
ALPHA_GRID = (1e-10, 1e-8, 1e-6, 1e-4, 1e-3, 1e-2, 1e-1)

#: IPOPT options of a predicted primal-dual start.  ``tuned``: the barrier starts at 1e-7 (a
#: prediction is not exact, so not at the 1e-9 that would trust it completely) and the point and the
#: bound multipliers are pushed 1e-7 off their bounds (benchmarks/RESULTS_scale.md, the options study).
START_PRESETS: dict[str, dict] = {
    "tuned": {**WARM_START_OPTIONS, "mu_init": 1e-7, "warm_start_bound_push": 1e-7,
              "warm_start_bound_frac": 1e-7, "warm_start_mult_bound_push": 1e-7},
    "warm": dict(WARM_START_OPTIONS),
    "near": dict(NEAR_START_OPTIONS),
    "default": {},
}

#: ``regressor``: PCA + ridge, or the suite's MLP.
REGRESSORS = ("ridge", "mlp")


class RidgePCA:
    """Standardised inputs -> first ``k`` principal components -> ridge to standardised outputs."""

    def __init__(self, alpha: float | None = None, n_components: int | None = None, seed: int = 0,
                 val_frac: float = 0.1):
        self.alpha, self.k, self.seed, self.val_frac = alpha, n_components, seed, val_frac
        self.val_mse: dict[float, float] = {}

    def _design(self, x: np.ndarray) -> np.ndarray:
        return (x[:, self.cols] - self.x_mu) / self.x_sd

    def _solve(self, xs: np.ndarray, ys: np.ndarray, rel_alpha: float) -> np.ndarray:
        u, s, vt = np.linalg.svd(xs, full_matrices=False)
        k = len(s) if self.k is None else min(int(self.k), len(s))
        u, s, vt = u[:, :k], s[:k], vt[:k]
        lam = rel_alpha * (s[0] ** 2 if len(s) else 1.0)
        return vt.T @ ((s / (s ** 2 + lam))[:, None] * (u.T @ ys))

    def fit(self, x: np.ndarray, y: np.ndarray) -> "RidgePCA":
        sd = x.std(axis=0)
        self.cols = np.flatnonzero(sd > 1e-12 * max(1.0, float(np.abs(x).max(initial=0.0))))
        self.x_mu, self.x_sd = x[:, self.cols].mean(axis=0), sd[self.cols]
        self.y_mu = y.mean(axis=0)
        ysd = y.std(axis=0)
        self.y_sd = np.where(ysd > 0, ysd, 1.0)
        xs, ys = self._design(x), (y - self.y_mu) / self.y_sd
        alpha = self.alpha
        if alpha is None:
            n_val = max(1, int(round(self.val_frac * len(x)))) if len(x) > 2 else 0
            alpha = ALPHA_GRID[len(ALPHA_GRID) // 2]
            if n_val:
                perm = np.random.default_rng(self.seed).permutation(len(x))
                va, tr = perm[:n_val], perm[n_val:]
                for a in ALPHA_GRID:
                    w = self._solve(xs[tr], ys[tr], a)
                    self.val_mse[a] = float(np.mean((xs[va] @ w - ys[va]) ** 2))
                alpha = min(self.val_mse, key=self.val_mse.get)
        self.alpha_used = float(alpha)
        self.w = self._solve(xs, ys, self.alpha_used)
        return self

    def predict(self, x: np.ndarray) -> np.ndarray:
        return self.y_mu + self.y_sd * (self._design(x) @ self.w)


class RegressionPD(Method):
    """Load -> full primal point and multipliers (see the module's docstring)."""

    name = "regression_pd"
    param_defaults = {"dual": True, "regressor": "ridge", "alpha": None, "n_components": None, "start_options": "tuned"}
    param_checks = {"dual": checks.boolean, "regressor": partial(checks.choice, options=REGRESSORS),
                    "alpha": partial(checks.number, lo=0, lo_open=True, none_ok=True),
                    "n_components": partial(checks.integer, lo=1, none_ok=True),
                    "start_options": partial(checks.choice, options=tuple(START_PRESETS))}

    def _settings(self) -> tuple[str, bool, str]:
        return self.params["regressor"], bool(self.params["dual"]), self.params["start_options"]

    def fit(self, train: pd.DataFrame) -> dict:
        reg, self.dual, _ = self._settings()
        nlp = self.ctx.acopf
        x = loads_matrix(train)
        y = stack_state(train, nlp.nx, nlp.ng_constraints)
        if not self.dual:
            y = y[:, :nlp.nx]
        info: dict = {"n_train": int(len(x)), "n_outputs": int(y.shape[1])}
        if reg == "ridge":
            model = RidgePCA(self.params["alpha"], self.params["n_components"], seed=self.ctx.seed).fit(x, y)
            info.update(alpha=model.alpha_used, n_inputs_varying=int(len(model.cols)))
        else:
            from acopfbench.learning.models import MLPRegressor
            model = MLPRegressor(self.ctx.train, name=self.curve_prefix + "nn")
            h = model.fit(x, y)
            info.update(val_loss=h.best_val_loss, curves={"nn": h})
        self.models = {"nn": model} if reg == "mlp" else {}
        self.regressor = model
        self.training_info = info
        return info

    def predict_state(self, test: pd.DataFrame) -> tuple[np.ndarray, float]:
        """Predicted ``[x, lam_g, lam_x]`` (or ``x`` alone) per test load and the batch's wall time."""
        x = loads_matrix(test)
        t0 = time.perf_counter()
        y = self.regressor.predict(x)
        return y, time.perf_counter() - t0

    def start_from_state(self, row: np.ndarray, options: dict | None = None) -> Start | None:
        """The start of one predicted state (x clipped into its bounds); None when it holds NaN or inf."""
        nlp = self.ctx.acopf
        if not np.all(np.isfinite(row)):
            return None
        _, _, preset = self._settings()
        opts = dict(START_PRESETS["near" if not self.dual and preset in ("tuned", "warm") else preset])
        opts.update(options or {})
        x0 = np.clip(row[:nlp.nx], nlp.lbx, nlp.ubx)
        if not self.dual:
            return Start(self.name, x0, options=opts)
        ng = nlp.ng_constraints
        return Start(self.name, x0, lam_g0=row[nlp.nx:nlp.nx + ng], lam_x0=row[nlp.nx + ng:], options=opts)

    def predict(self, test: pd.DataFrame) -> Prediction:
        y, t_inf = self.predict_state(test)
        t0 = time.perf_counter()
        starts = [self.start_from_state(r) for r in y]
        return Prediction(starts=starts, inference_time_s=t_inf + time.perf_counter() - t0)
