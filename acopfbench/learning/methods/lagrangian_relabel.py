"""A faster learned start that keeps Algorithm 1's global quality.

The paper notes that Algorithm 1 "improves the solution quality in the training data set": run it
on the training loads, relabel each with the solution IPOPT reaches from the Algorithm-1 start
(when it converges), then train one MLP from the load to the full primal point (va, vm, pg, qg)
and, with ``dual: true``, to the multipliers (lam_g, lam_x) too.  Its prediction warm-starts
IPOPT with options that honour a start close to the optimum: ``start_options: near``
(:data:`acopfbench.opf.start.NEAR_START_OPTIONS`, small ``mu_init``, ``bound_push``, ``bound_frac``)
for a primal start, the warm-start options (:data:`acopfbench.opf.start.WARM_START_OPTIONS`) when
duals are passed; ``start_options: default`` uses the harness's options unchanged.  Parameters:
``variant`` (Algorithm 1's, whose targets the dataset computes), ``dual``, ``start_options``.
"""

from __future__ import annotations

import time
from functools import partial

import numpy as np
import pandas as pd

from acopfbench.core import checks
from acopfbench.core.errors import DatasetError
from acopfbench.opf.start import NEAR_START_OPTIONS, WARM_START_OPTIONS, Start
from acopfbench.core.progress import Progress
from acopfbench.core.tolerances import IMPROVEMENT_RTOL
from acopfbench.learning.methods.base import Method, Prediction, loads_matrix
from acopfbench.learning.methods.lagrangian import LagrangianMethod, check_variant

#: ``start_options``: the options of the predicted start (near or warm: the near-optimum or the
#: warm-start options, by ``dual``; default: the harness's alone).
START_OPTIONS = ("near", "warm", "default")


class LagrangianRelabel(Method):
    name = "lagrangian_relabel"
    param_defaults = {"variant": "faithful", "dual": False, "start_options": "near"}
    param_checks = {"variant": check_variant, "dual": checks.boolean,
                    "start_options": partial(checks.choice, options=START_OPTIONS)}

    @classmethod
    def dataset_needs(cls, params) -> dict:
        return LagrangianMethod.dataset_needs(params)  # Algorithm 1's targets, of its variant

    def fit(self, train: pd.DataFrame) -> dict:
        from acopfbench.learning.models import MLPRegressor
        nlp = self.ctx.acopf
        alg1 = LagrangianMethod(self.params, self.ctx)
        alg1.curve_prefix = "alg1_"
        info1 = alg1.fit(train)
        pred = alg1.predict(train)
        xs, lgs, lxs, keep, costs, labels, failed = [], [], [], [], [], [], {}
        steps = Progress(len(train), desc="relabel training loads with Algorithm 1", unit="load")
        for i, (st, r) in enumerate(steps.iterate(zip(pred.starts, train.itertuples()))):
            if st is None:
                continue
            res = nlp.solve(r.pd, r.qd, start=st, options=self.ctx.ipopt_options)
            if not res.success:
                failed[res.status] = failed.get(res.status, 0) + 1
            if res.success:
                xs.append(res.x)
                lgs.append(res.lam_g)
                lxs.append(res.lam_x)
                keep.append(i)
                costs.append(res.objective)
                labels.append(r.objective)
        _require_relabelled(len(keep), len(train), sum(st is None for st in pred.starts), failed)
        keep = np.array(keep, dtype=int)
        x = loads_matrix(train)[keep]
        self.dual = bool(self.params["dual"])
        y = np.array(xs)
        if self.dual:
            y = np.hstack([y, np.array(lgs), np.array(lxs)])
        nn = MLPRegressor(self.ctx.train, name=self.curve_prefix + "nn")
        h = nn.fit(x, y)
        self.models = {"nn": nn, **{f"alg1_{k}": v for k, v in alg1.models.items()}}
        costs, labels = np.array(costs), np.array(labels)
        self.training_info = {
            **{f"alg1_{k}": v for k, v in info1.items() if k != "curves"},
            "n_relabelled": int(len(keep)), "n_train": int(len(train)),
            "relabel_improved": int(np.sum(costs < labels * (1 - IMPROVEMENT_RTOL))),
            "relabel_cost_ratio_mean": float(np.mean(costs / labels)) if len(keep) else np.nan,
            "val_loss": h.best_val_loss,
            "curves": {"nn": h, **{f"alg1_{k}": v for k, v in info1["curves"].items()}},
        }
        return self.training_info

    def predict(self, test: pd.DataFrame) -> Prediction:
        nlp = self.ctx.acopf
        x = loads_matrix(test)
        t0 = time.perf_counter()
        y = self.models["nn"].predict(x)
        t_inf = time.perf_counter() - t0
        preset = self.params["start_options"]
        starts = []
        for row in y:
            if not np.all(np.isfinite(row)):
                starts.append(None)
                continue
            x0 = row[:nlp.nx]
            if self.dual:
                ng = nlp.ng_constraints
                starts.append(Start(self.name, x0, lam_g0=row[nlp.nx:nlp.nx + ng], lam_x0=row[nlp.nx + ng:],
                                    options=dict(WARM_START_OPTIONS) if preset != "default" else {}))
            else:
                starts.append(Start(self.name, x0, options=dict(NEAR_START_OPTIONS) if preset != "default" else {}))
        return Prediction(starts=starts, inference_time_s=t_inf)


#: The fewest relabelled training loads the network is trained on (one for training, one for validation).
MIN_RELABELLED = 2


def _require_relabelled(n_kept: int, n_train: int, n_unusable: int, failed: dict[str, int]) -> None:
    """Refuse to train on fewer than :data:`MIN_RELABELLED` loads that Algorithm 1 relabelled
    (``failed``: IPOPT status -> count of the solves that failed)."""
    if n_kept < MIN_RELABELLED:
        statuses = ", ".join(f"{k}: {v}" for k, v in sorted(failed.items(), key=lambda kv: -kv[1])) or "none"
        raise DatasetError(
            f"method=lagrangian_relabel: Algorithm 1 reached an ACOPF solution on {n_kept} of the {n_train} "
            f"training loads ({n_unusable} predicted starts unusable; failed solves: {statuses}), too few to "
            f"train on (at least {MIN_RELABELLED}); expected a training set Algorithm 1 can relabel: more loads "
            f"(data.n_samples), a lower local_frac, or another method.variant")
