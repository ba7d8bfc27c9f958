"""Fully connected networks and their training (torch).

The paper's two networks are instances of :class:`MLPRegressor`:

* NN1 ``g_acopf``: load (pd, qd) -> power-balance multipliers (lam_p, lam_q);
* NN2 ``g_dual``: (pd, qd, lam_p, lam_q) -> partial-Lagrangian minimiser (vm, va);

both with 2 hidden layers, ReLU and a linear output (section V).  The Baker 2020 baseline uses
sigmoid activations in every layer, its outputs mapped onto the variables' bounds.  Inputs and
outputs are standardised (constant columns get unit scale), the loss is MSE, the optimiser Adam,
with early stopping on a validation split; training is seeded and reproducible on the CPU, and a
GPU is used when one is there (``device="auto"``).
"""

from __future__ import annotations

import copy
import logging
import time
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from acopfbench.learning.train_config import TrainConfig
from acopfbench.core.progress import Progress, emit_metrics
from acopfbench.data.trainset import validation_split

log = logging.getLogger(__name__)

__all__ = ["History", "MLPRegressor", "Standardizer", "TrainConfig", "mlp", "resolve_device"]


def resolve_device(device: str) -> torch.device:
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


class Standardizer:
    """Affine map ``z = (x - mean) / scale`` per column; constant columns get scale 1."""

    def __init__(self, x: np.ndarray):
        self.mean = x.mean(axis=0)
        sd = x.std(axis=0)
        self.scale = np.where(sd > 1e-12 * np.maximum(1.0, np.abs(self.mean)), sd, 1.0)

    def __call__(self, x):
        return (x - self.mean) / self.scale

    def inverse(self, z):
        return z * self.scale + self.mean

    def state(self):
        return {"mean": self.mean.tolist(), "scale": self.scale.tolist()}


_ACT = {"relu": nn.ReLU, "sigmoid": nn.Sigmoid, "tanh": nn.Tanh}


def mlp(n_in: int, n_out: int, hidden, activation: str, output: str) -> nn.Sequential:
    if activation not in _ACT:
        raise ValueError(f"unknown activation {activation!r}; valid: {', '.join(_ACT)}")
    layers, prev = [], n_in
    for h in hidden:
        layers += [nn.Linear(prev, h), _ACT[activation]()]
        prev = h
    layers.append(nn.Linear(prev, n_out))
    if output == "sigmoid":
        layers.append(nn.Sigmoid())
    elif output != "linear":
        raise ValueError(f"unknown output activation {output!r}; valid: linear, sigmoid")
    return nn.Sequential(*layers)


@dataclass
class History:
    train_loss: list[float] = field(default_factory=list)
    val_loss: list[float] = field(default_factory=list)
    best_epoch: int = 0
    time_s: float = 0.0

    @property
    def best_val_loss(self) -> float:
        """The validation loss at the best epoch (the weights kept); NaN without a validation split."""
        return self.val_loss[self.best_epoch] if self.val_loss else np.nan


class MLPRegressor:
    """An MLP from ``X`` to ``Y`` with standardised inputs; outputs standardised (linear output)
    or mapped from [0, 1] onto ``[y_lo, y_hi]`` (sigmoid output)."""

    def __init__(self, config: TrainConfig | None = None, y_lo=None, y_hi=None, name: str = "nn",
                 progress: bool | None = None):
        self.cfg = config or TrainConfig()
        self.y_lo, self.y_hi = y_lo, y_hi
        self.name = name  # in the log and the metrics: curve.<name>.train_loss / val_loss per epoch
        self.progress = progress  # a bar in a terminal (None: when stderr is one); log lines always
        self.net: nn.Sequential | None = None
        self.history = History()

    # --- target transforms -------------------------------------------------------------------
    def _y_to_z(self, y):
        if self.cfg.output == "sigmoid":
            span = np.where(self.y_hi > self.y_lo, self.y_hi - self.y_lo, 1.0)
            return np.clip((y - self.y_lo) / span, 0.0, 1.0)
        return self.ys(y)

    def _check_data(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """``x``, ``y`` as float64 2-D arrays with equal rows and finite values (else ValueError);
        a sigmoid output also needs its bounds."""
        x = np.asarray(x, np.float64)
        y = np.asarray(y, np.float64)
        if x.ndim != 2 or y.ndim != 2 or len(x) != len(y):
            raise ValueError(f"fit needs 2-D X and Y with equal rows, got {x.shape} and {y.shape}")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            raise ValueError("training data contain NaN or inf")
        if self.cfg.output == "sigmoid":
            if self.y_lo is None or self.y_hi is None:
                raise ValueError("a sigmoid output needs the bounds y_lo, y_hi")
            self.y_lo = np.asarray(self.y_lo, float)
            self.y_hi = np.asarray(self.y_hi, float)
        return x, y

    def _train_epoch(self, opt, lossf, xt, yt, order) -> float:
        """One pass over the training rows in ``order`` in mini-batches; the mean training loss."""
        self.net.train()
        tot = 0.0
        for i in range(0, len(order), self.cfg.batch_size):
            b = order[i:i + self.cfg.batch_size].to(self.device)
            opt.zero_grad()
            loss = lossf(self.net(xt[b]), yt[b])
            loss.backward()
            opt.step()
            tot += loss.item() * len(b)
        return tot / max(1, len(order))

    def fit(self, x: np.ndarray, y: np.ndarray) -> History:
        """Train on ``x`` (n, n_in) -> ``y`` (n, n_out): Adam on the MSE of the standardised
        outputs, early stopping on a validation split (the best epoch's weights kept)."""
        cfg = self.cfg
        x, y = self._check_data(x, y)
        self.history = History()
        self._tf = None
        torch.manual_seed(cfg.seed)
        self.device = resolve_device(cfg.device)
        self.xs = Standardizer(x)
        if cfg.output == "linear":
            self.ys = Standardizer(y)
        xz = self.xs(x).astype(np.float32)
        yz = self._y_to_z(y).astype(np.float32)
        val, tr = validation_split(len(x), cfg.val_frac, cfg.seed)
        n_val = len(val)
        self.net = mlp(x.shape[1], y.shape[1], cfg.hidden, cfg.activation, cfg.output).to(self.device)
        opt = torch.optim.Adam(self.net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        lossf = nn.MSELoss()
        xt = torch.from_numpy(xz).to(self.device)
        yt = torch.from_numpy(yz).to(self.device)
        best, best_state, wait = np.inf, None, 0
        t0 = time.perf_counter()
        gen = torch.Generator().manual_seed(cfg.seed)
        tr_t = torch.from_numpy(tr)
        log.info("train %s: %d -> %d, hidden %s, %s; %d training / %d validation samples, at most %d epochs "
                 "(patience %d) on %s", self.name, x.shape[1], y.shape[1], list(cfg.hidden), cfg.activation,
                 len(tr), n_val, cfg.max_epochs, cfg.patience, self.device)
        bar = Progress(cfg.max_epochs, desc=f"train {self.name}", unit="epoch", logger=log, bar=self.progress)
        for epoch in range(cfg.max_epochs):
            losses = {"train_loss": self._train_epoch(opt, lossf, xt, yt, tr_t[torch.randperm(len(tr_t), generator=gen)])}
            self.history.train_loss.append(losses["train_loss"])
            stop = False
            if n_val:
                self.net.eval()
                with torch.no_grad():
                    vl = float(lossf(self.net(xt[val]), yt[val]))
                self.history.val_loss.append(vl)
                losses["val_loss"] = vl
                if vl < best - 1e-12:
                    best, best_state, wait = vl, copy.deepcopy(self.net.state_dict()), 0
                    self.history.best_epoch = epoch
                else:
                    wait += 1
                    stop = wait >= cfg.patience
            emit_metrics({f"curve.{self.name}.{k}": v for k, v in losses.items()}, step=epoch)
            bar.update(1, **losses)
            if stop:
                break
        bar.close()
        if best_state is not None:
            self.net.load_state_dict(best_state)
        self.net.eval()
        self.history.time_s = time.perf_counter() - t0
        self._log_trained(best if n_val else None)
        return self.history

    def _log_trained(self, best: float | None) -> None:
        h = self.history
        log.info("train %s: %d epochs in %.1f s, best epoch %d, train loss %.4g, validation loss %s", self.name,
                 len(h.train_loss), h.time_s, h.best_epoch, h.train_loss[-1] if h.train_loss else float("nan"),
                 f"{best:.4g}" if best is not None else "-")
        emit_metrics({f"time.train_{self.name}_s": h.time_s})

    def _affine(self):
        """Cached float32 tensors of the input and output transforms (on the model's device)."""
        if getattr(self, "_tf", None) is None:
            f = lambda a: torch.as_tensor(np.asarray(a, np.float32), device=self.device)  # noqa: E731
            if self.cfg.output == "sigmoid":
                out = (f(self.y_hi - self.y_lo), f(self.y_lo))
            else:
                out = (f(self.ys.scale), f(self.ys.mean))
            self._tf = (f(self.xs.mean), f(1.0 / self.xs.scale), *out)
        return self._tf

    def predict_tensor(self, x: torch.Tensor) -> torch.Tensor:
        """Prediction on a float32 tensor (inputs and outputs in original units)."""
        xm, xinv, ys, ym = self._affine()
        with torch.inference_mode():
            return self.net((x - xm) * xinv) * ys + ym

    def predict(self, x: np.ndarray) -> np.ndarray:
        """Predicted outputs (n, n_out) float64 for inputs ``x`` (n, n_in); the transforms and the
        network run in float32 torch (one copy in, one out)."""
        if self.net is None:
            raise RuntimeError("model is not trained; call fit() first")
        x = np.atleast_2d(np.asarray(x))
        xt = torch.as_tensor(x, dtype=torch.float32, device=self.device)
        return self.predict_tensor(xt).cpu().numpy().astype(np.float64)

    def state_dict(self) -> dict:
        return {"config": self.cfg.__dict__, "weights": {k: v.cpu() for k, v in self.net.state_dict().items()},
                "x_scaler": self.xs.state(), "y_scaler": self.ys.state() if self.cfg.output == "linear" else None,
                "y_lo": None if self.y_lo is None else np.asarray(self.y_lo).tolist(),
                "y_hi": None if self.y_hi is None else np.asarray(self.y_hi).tolist()}

