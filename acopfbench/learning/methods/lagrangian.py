"""Algorithm 1 of the paper: learn the multipliers, then the partial-Lagrangian minimiser.

NN1 maps the load (pd, qd) to the power-balance multipliers (lam_p, lam_q) of the training label;
NN2 maps (pd, qd, lam_p, lam_q) to the minimiser (vm, va) of the partial Lagrangian (eq. 2) at the
label's multipliers (variant ``variant`` of :data:`acopfbench.opf.lagrangian.VARIANTS`).  At test time
NN2 is fed NN1's prediction; pg and qg are completed from the power-flow equations and IPOPT solves
the full ACOPF from that point with the harness's options.  Parameter: ``variant``; the dataset
computes that variant's targets with the labels (:meth:`LagrangianMethod.dataset_needs`).
"""

from __future__ import annotations

import time
from functools import partial

import numpy as np
import pandas as pd

from acopfbench.core import checks
from acopfbench.learning.methods.base import Method, Prediction, col, loads_matrix
from acopfbench.opf.lagrangian import VARIANTS

#: The check of a ``variant`` parameter: one of the partial Lagrangian's variants.
check_variant = partial(checks.choice, options=tuple(VARIANTS))


class LagrangianMethod(Method):
    name = "lagrangian"
    param_defaults = {"variant": "faithful"}
    param_checks = {"variant": check_variant}

    @classmethod
    def dataset_needs(cls, params) -> dict:
        return {"lagrangian_variants": [params["variant"]]}

    def fit(self, train: pd.DataFrame) -> dict:
        from acopfbench.learning.models import MLPRegressor
        v = self.params["variant"]
        key = f"lag_{v}_vm"
        if key not in train:
            raise ValueError(f"the dataset has no Lagrangian targets for variant {v!r}; add it to "
                             f"data.lagrangian_variants")
        x = loads_matrix(train)
        mu = np.hstack([col(train, "lam_p"), col(train, "lam_q")])
        nn1 = MLPRegressor(self.ctx.train, name=self.curve_prefix + "nn1")
        h1 = nn1.fit(x, mu)
        ok = train[f"lag_{v}_success"].astype(bool).to_numpy()
        x2 = np.hstack([x, mu])[ok]
        y2 = np.hstack([col(train, f"lag_{v}_vm"), col(train, f"lag_{v}_va")])[ok]
        nn2 = MLPRegressor(self.ctx.train, name=self.curve_prefix + "nn2")
        h2 = nn2.fit(x2, y2)
        self.models = {"nn1": nn1, "nn2": nn2}
        self.training_info = {"variant": v, "n_train_nn1": int(len(x)), "n_train_nn2": int(ok.sum()),
                              "lagrangian_failed_rows": int((~ok).sum()),
                              "nn1_val_loss": h1.best_val_loss,
                              "nn2_val_loss": h2.best_val_loss,
                              "curves": {"nn1": h1, "nn2": h2}}
        return self.training_info

    def predict_voltages(self, x: np.ndarray):
        """(vm, va, mu) predicted for loads ``x``: NN1 then NN2 on (x, NN1(x)), in float32 torch."""
        import torch
        nb = self.ctx.net.n_bus
        nn1, nn2 = self.models["nn1"], self.models["nn2"]
        xt = torch.as_tensor(np.atleast_2d(x), dtype=torch.float32, device=nn1.device)
        mu = nn1.predict_tensor(xt)
        y = nn2.predict_tensor(torch.cat([xt, mu], dim=1)).cpu().numpy().astype(np.float64)
        return y[:, :nb], y[:, nb:], mu.cpu().numpy().astype(np.float64)

    def predict(self, test: pd.DataFrame) -> Prediction:
        x = loads_matrix(test)
        t0 = time.perf_counter()
        vm, va, mu = self.predict_voltages(x)
        t_inf = time.perf_counter() - t0
        starts = [self.start_from_voltages(vm[i], va[i], r.pd, r.qd, kind=self.name)
                  for i, r in enumerate(test.itertuples())]
        return Prediction(starts=starts, inference_time_s=t_inf, extra={"mu": mu})
