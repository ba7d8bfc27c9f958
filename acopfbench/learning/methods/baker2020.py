"""Baseline of Baker (2020): learn generator set-points, recover the state by an AC power flow.

A network with sigmoid activations in every layer maps the load to generator active powers pg and
generator voltage set-points vg; its output sigmoid, in (0, 1), is mapped affinely onto an interval
per output (``method.output_map``):

* ``bounds`` (the paper's): the variable's bounds, ``[pmin, pmax]`` and ``[vmin, vmax]`` of the
  generator's bus;
* ``labels`` (the default): the bounds intersected with the training labels' range widened by
  :data:`LABEL_MARGIN` of that range on each side (at least :data:`MIN_MARGIN` p.u.), so that the
  sigmoid's resolution is spent where the set-points are.  With the paper's map a generator whose
  bounds are far wider than its dispatch cannot be resolved: on case30loopmod (Pmax 300000 MW,
  dispatch about 95 MW) its predicted-cost ratio is 8.34 and no power flow converges.

Either way every prediction lies within the bounds.  The AC power flow
(:mod:`acopfbench.opf.powerflow`) recovers the full state; the slack generator takes the real
balance.  Two measures are reported: the paper's (cost of the *predicted* pg over the global cost,
assuming feasibility) and the honest one (cost after the power flow, with the slack's real output,
and the largest violation of V, Qg, slack Pg and line limits).  The map is a method parameter, so
it is logged with every run (``method.output_map``) and stored with every test instance.
"""

from __future__ import annotations

import time
from functools import partial

import numpy as np
import pandas as pd

from acopfbench.core import checks
from acopfbench.core.errors import ConfigError
from acopfbench.learning.train_config import TrainConfig
from acopfbench.opf.powerflow import PowerFlow
from acopfbench.learning.methods.base import InstanceRecord, Method, Prediction, col, loads_matrix

#: Output maps of ``method.output_map``; the first is the default.
OUTPUT_MAPS = ("labels", "bounds")
#: ``labels`` map: the training range is widened by this fraction of itself on each side ...
LABEL_MARGIN = 0.1
#: ... and by at least this much (p.u.; 0.1 MW at a 100 MVA base), so a constant label has room.
MIN_MARGIN = 1e-3


def output_interval(y: np.ndarray, lo: np.ndarray, hi: np.ndarray, output_map: str):
    """The interval ``[a, b]`` (per output column) onto which the output sigmoid is mapped, for
    training labels ``y`` (n, n_out) and variable bounds ``lo``, ``hi`` (n_out,): the bounds for
    ``bounds``; for ``labels`` the bounds intersected with ``[min y - m, max y + m]``, ``m`` =
    max(LABEL_MARGIN (max y - min y), MIN_MARGIN)."""
    if output_map == "bounds":
        return np.asarray(lo, float), np.asarray(hi, float)
    if output_map != "labels":
        raise ConfigError(f"method.output_map={output_map!r}: expected one of {', '.join(OUTPUT_MAPS)}")
    ymin, ymax = y.min(axis=0), y.max(axis=0)
    m = np.maximum(LABEL_MARGIN * (ymax - ymin), MIN_MARGIN)
    return np.maximum(lo, ymin - m), np.minimum(hi, ymax + m)


class Baker2020(Method):
    name = "baker2020"
    kind = "power_flow"  # its final step: an AC power flow from the predicted set-points, no ACOPF
    param_defaults = {"output_map": OUTPUT_MAPS[0]}
    param_checks = {"output_map": partial(checks.choice, options=OUTPUT_MAPS)}

    def __init__(self, params: dict, ctx):
        super().__init__(params, ctx)
        self.output_map = str(self.params["output_map"])

    def fit(self, train: pd.DataFrame) -> dict:
        from acopfbench.learning.models import MLPRegressor
        net = self.ctx.net
        x = loads_matrix(train)
        vg = col(train, "vm")[:, net.gen_bus]
        y = np.hstack([col(train, "pg"), vg])
        lo, hi = output_interval(y, np.r_[net.pmin, net.vmin[net.gen_bus]], np.r_[net.pmax, net.vmax[net.gen_bus]],
                                 self.output_map)
        cfg = TrainConfig(**{**self.ctx.train.__dict__, "activation": "sigmoid", "output": "sigmoid"})
        nn = MLPRegressor(cfg, y_lo=lo, y_hi=hi, name=self.curve_prefix + "nn")
        h = nn.fit(x, y)
        self.models = {"nn": nn}
        self.pf = PowerFlow(net)
        self.training_info = {"n_train": int(len(x)), "val_loss": h.best_val_loss,
                              "curves": {"nn": h}, "output_map": self.output_map}
        return self.training_info

    def predict(self, test: pd.DataFrame) -> Prediction:
        x = loads_matrix(test)
        t0 = time.perf_counter()
        y = self.models["nn"].predict(x)
        t_inf = time.perf_counter() - t0
        ng = self.ctx.net.n_gen
        return Prediction(starts=[None] * len(test), inference_time_s=t_inf,
                          extra={"pg": y[:, :ng], "vg": y[:, ng:]})

    def solve_instance(self, i: int, row, pred: Prediction) -> InstanceRecord:
        """The power flow from the predicted (pg, vg) of load ``i``: the predicted cost (the paper's
        measure), the cost after the power flow and the violations; a prediction holding NaN or inf
        is not solved (a fallback, with infinite violation)."""
        net = self.ctx.net
        pg, vg = pred.extra["pg"][i], pred.extra["vg"][i]
        rec = {"predicted_cost": net.total_cost(pg), "output_map": self.output_map}
        if not (np.all(np.isfinite(pg)) and np.all(np.isfinite(vg))):
            rec.update(pf_converged=False, pf_cost=np.nan, max_violation=np.inf)
            return InstanceRecord(fallback=True, extra=rec)
        pf = self.pf.solve(pg, vg=vg, pd=row.pd, qd=row.qd)
        rec.update(pf_converged=bool(pf.converged), pf_iterations=pf.iterations, pf_time_s=pf.time_s,
                   pf_cost=net.total_cost(pf.pg) if pf.converged else np.nan,
                   max_violation=pf.max_violation if pf.converged else np.inf,
                   **{f"violation_{k}": v for k, v in pf.violations.items()})
        return InstanceRecord(extra=rec)
