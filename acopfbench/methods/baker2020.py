"""Baseline of Baker (2020): learn generator set-points, recover the state by an AC power flow.

A network with sigmoid activations in every layer (the output's sigmoid mapped onto the bounds)
maps the load to generator active powers pg and generator voltage set-points vg.  The AC power
flow (:mod:`acopfbench.powerflow`) recovers the full state; the slack generator takes the real
balance.  Two measures are reported: the paper's (cost of the *predicted* pg over the global cost,
assuming feasibility) and the honest one (cost after the power flow, with the slack's real output,
and the largest violation of V, Qg, slack Pg and line limits).
"""

from __future__ import annotations

import time

import numpy as np
import pandas as pd

from ..models import MLPRegressor, TrainConfig
from ..powerflow import PowerFlow
from .base import Method, Prediction, col, loads_matrix


class Baker2020(Method):
    name = "baker2020"
    uses_ipopt = False

    def fit(self, train: pd.DataFrame) -> dict:
        net = self.ctx.net
        x = loads_matrix(train)
        vg = col(train, "vm")[:, net.gen_bus]
        y = np.hstack([col(train, "pg"), vg])
        lo = np.r_[net.pmin, net.vmin[net.gen_bus]]
        hi = np.r_[net.pmax, net.vmax[net.gen_bus]]
        cfg = TrainConfig(**{**self.ctx.train.__dict__, "activation": "sigmoid", "output": "sigmoid"})
        nn = MLPRegressor(cfg, y_lo=lo, y_hi=hi, name=self.curve_prefix + "nn")
        h = nn.fit(x, y)
        self.models = {"nn": nn}
        self.pf = PowerFlow(net)
        self.training_info = {"n_train": int(len(x)), "val_loss": h.val_loss[h.best_epoch] if h.val_loss else np.nan,
                              "curves": {"nn": h}}
        return self.training_info

    def predict(self, test: pd.DataFrame) -> Prediction:
        x = loads_matrix(test)
        t0 = time.perf_counter()
        y = self.models["nn"].predict(x)
        t_inf = time.perf_counter() - t0
        ng = self.ctx.net.n_gen
        return Prediction(starts=[None] * len(test), inference_time_s=t_inf,
                          extra={"pg": y[:, :ng], "vg": y[:, ng:]})

    def solve_instance(self, i: int, row, pred: Prediction) -> dict:
        net = self.ctx.net
        pg, vg = pred.extra["pg"][i], pred.extra["vg"][i]
        rec = {"predicted_cost": net.total_cost(pg)}
        if not (np.all(np.isfinite(pg)) and np.all(np.isfinite(vg))):
            rec.update(pf_converged=False, pf_cost=np.nan, max_violation=np.inf, fallback=True)
            return rec
        pf = self.pf.solve(pg, vg=vg, pd=row.pd, qd=row.qd)
        rec.update(pf_converged=bool(pf.converged), pf_iterations=pf.iterations, pf_time_s=pf.time_s,
                   pf_cost=net.total_cost(pf.pg) if pf.converged else np.nan,
                   max_violation=pf.max_violation if pf.converged else np.inf,
                   fallback=False, **{f"violation_{k}": v for k, v in pf.violations.items()})
        return rec
