"""What every method shares: the run context, the start it hands the harness, the interface."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..acopf import ACOPF, Start, primal_start
from ..models import TrainConfig
from ..network import Network


@dataclass
class Context:
    """Built once per run: the network, its pre-built NLPs and the run's settings."""

    net: Network
    acopf: ACOPF
    seed: int = 0
    train: TrainConfig = field(default_factory=TrainConfig)
    ipopt_options: dict = field(default_factory=dict)  # harness options on top of the defaults
    lagrangians: dict = field(default_factory=dict)  # variant -> PartialLagrangian (built on demand)

    def lagrangian(self, variant: str):
        if variant not in self.lagrangians:
            from ..lagrangian import make_lagrangian
            self.lagrangians[variant] = make_lagrangian(self.net, variant)
        return self.lagrangians[variant]


@dataclass
class Prediction:
    """A method's output for the test loads: one start per load (None: the method solves itself)."""

    starts: list
    inference_time_s: float  # wall time of the prediction step for all loads (batched)
    extra: dict = field(default_factory=dict)


class Method:
    """Interface: ``fit(train)`` then ``predict(test)``; ``solve_instance`` runs the final solve."""

    name = "method"
    uses_ipopt = True
    curve_prefix = ""  # before the model names in the training curves (curve.<prefix>nn1.train_loss)

    def __init__(self, params: dict, ctx: Context):
        self.params = dict(params or {})
        self.ctx = ctx
        self.training_info: dict = {}
        self.models: dict = {}

    def fit(self, train: pd.DataFrame) -> dict:
        return {}

    def predict(self, test: pd.DataFrame) -> Prediction:
        raise NotImplementedError

    def start_from_voltages(self, vm, va, pd_, qd_, kind, options=None) -> Start | None:
        """Primal start at predicted voltages (pg, qg completed from the power-flow equations);
        ``None`` when the prediction holds NaN or inf (the harness then falls back to flat)."""
        vm, va = np.asarray(vm, float), np.asarray(va, float)
        if not (np.all(np.isfinite(vm)) and np.all(np.isfinite(va))):
            return None
        return primal_start(self.ctx.acopf, vm, va, pd=pd_, qd=qd_, kind=kind, options=options)


def loads_matrix(df: pd.DataFrame) -> np.ndarray:
    """Inputs (pd, qd) of every row as one (n, 2 n_bus) array (p.u.)."""
    return np.hstack([np.stack(df["pd"].to_numpy()), np.stack(df["qd"].to_numpy())])


def col(df: pd.DataFrame, name: str) -> np.ndarray:
    return np.stack([np.asarray(v, float) for v in df[name].to_numpy()])
