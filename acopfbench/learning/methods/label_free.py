"""The label-free learner: a network trained on the ACOPF's objective and the violations of its AC
equations and limits, never on a solver label (self-supervised primal-dual learning in the manner
of Park and Van Hentenryck, AAAI 2023; :mod:`acopfbench.learning.self_supervised`).

``fit`` reads only the training loads (``pd``, ``qd``); ``predict`` maps each test load to a full
primal point ``(va, vm, pg, qg)`` (``vm``, ``pg``, ``qg`` within their bounds by construction),
which IPOPT solves the ACOPF from with the harness's options, as every other start.  Parameters
(``conf/method/label_free.yaml``): ``loss`` (``primal_dual`` | ``penalty``), ``rounds``, ``rho``,
``rho_growth`` (their defaults: :class:`~acopfbench.learning.train_config.SelfSupervisedConfig`'s),
``epochs`` (200) and ``batch_size`` (64; where null, the ``model`` group's ``max_epochs`` and
``batch_size``; the epochs are split over the rounds); the network's shape and optimiser are the
``model`` group's.
"""

from __future__ import annotations

import dataclasses
import time
from functools import partial

import numpy as np
import pandas as pd

from acopfbench.core import checks
from acopfbench.opf.start import Start
from acopfbench.learning.methods.base import Method, Prediction, loads_matrix
from acopfbench.learning.train_config import LOSSES, SelfSupervisedConfig

#: The parameters that are the label-free training's settings (:class:`SelfSupervisedConfig`).
TRAINING = ("loss", "rounds", "rho", "rho_growth")


class LabelFree(Method):
    name = "label_free"
    param_defaults = {**{k: getattr(SelfSupervisedConfig, k) for k in TRAINING}, "epochs": 200, "batch_size": 64}
    param_checks = {"loss": partial(checks.choice, options=LOSSES), "rounds": partial(checks.integer, lo=1),
                    "rho": partial(checks.number, lo=0, lo_open=True), "rho_growth": partial(checks.number, lo=1),
                    "epochs": partial(checks.integer, lo=1, none_ok=True),
                    "batch_size": partial(checks.integer, lo=1, none_ok=True)}

    def settings(self) -> SelfSupervisedConfig:
        return SelfSupervisedConfig(**{k: type(getattr(SelfSupervisedConfig, k))(self.params[k]) for k in TRAINING})

    def train_config(self):
        """The ``model`` group's settings, ``epochs`` and ``batch_size`` replaced where not null."""
        over = {f: int(self.params[k]) for k, f in (("epochs", "max_epochs"), ("batch_size", "batch_size"))
                if self.params.get(k) is not None}
        return dataclasses.replace(self.ctx.train, **over)

    def fit(self, train: pd.DataFrame) -> dict:
        from acopfbench.learning.self_supervised import SelfSupervisedOPF
        loads = loads_matrix(train[["pd", "qd"]])  # the loads only: no label column is read
        model = SelfSupervisedOPF(self.ctx.acopf, self.train_config(), self.settings(), name=self.curve_prefix + "primal")
        r = model.fit(loads)
        self.models = {"primal": model}
        self.training_info = {"n_train": int(len(loads)), "rho_final": r.rho, "rounds": r.rounds,
                              "violation_val_median": r.violation_val, "objective_val_mean": r.objective_val,
                              "curves": {"primal": r.history}}
        return self.training_info

    def predict(self, test: pd.DataFrame) -> Prediction:
        nlp = self.ctx.acopf
        x = loads_matrix(test)
        t0 = time.perf_counter()
        va, vm, pg, qg = self.models["primal"].predict(x)
        t_inf = time.perf_counter() - t0
        starts = []
        for i in range(len(x)):
            x0 = nlp.pack(va[i], vm[i], pg[i], qg[i])
            starts.append(Start(self.name, x0) if np.all(np.isfinite(x0)) else None)
        return Prediction(starts=starts, inference_time_s=t_inf)
