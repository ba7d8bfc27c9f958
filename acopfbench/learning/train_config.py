"""The networks' architecture and training settings (no torch import: the configuration layer reads
it to build the ``model`` group's schema), and the label-free training's own
(:class:`SelfSupervisedConfig`, whose defaults the ``label_free`` method declares as its own)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from acopfbench.core import checks
from acopfbench.core.errors import ConfigError

#: The hidden layers' activations and the output maps :func:`acopfbench.learning.models.mlp` builds.
ACTIVATIONS = ("relu", "sigmoid", "tanh")
OUTPUTS = ("linear", "sigmoid")


@dataclass
class TrainConfig:
    """The networks' architecture and training: the ``model`` group of the config and the settings
    :class:`acopfbench.learning.models.MLPRegressor` trains with (one definition for both)."""

    hidden: list[int] = field(default_factory=lambda: [256, 256])  # hidden layer widths
    activation: str = "relu"  # relu | sigmoid | tanh
    output: str = "linear"  # linear | sigmoid (outputs scaled to [lo, hi])
    lr: float = 1e-3
    weight_decay: float = 0.0
    batch_size: int = 64
    max_epochs: int = 400
    patience: int = 30  # early stopping: epochs without a better validation loss
    val_frac: float = 0.1
    seed: int = 0
    device: str = "auto"  # auto: a GPU when there is one

    @classmethod
    def from_cfg(cls, model, seed: int) -> "TrainConfig":
        """The settings of a composed ``model`` group, seeded with the run's ``seed``."""
        cfg = cls(**{k: (tuple(v) if k == "hidden" else v) for k, v in dict(model).items()})
        cfg.seed = int(seed)
        return cfg


#: The label-free training's losses (:mod:`acopfbench.learning.self_supervised`).
LOSSES = ("primal_dual", "penalty")


@dataclass
class SelfSupervisedConfig:
    """The label-free training's settings beyond the network's (``model`` group)."""

    loss: str = "primal_dual"  # primal_dual | penalty
    rounds: int = 10  # outer rounds; each trains model.max_epochs // rounds epochs
    rho: float = 10.0  # initial penalty weight
    rho_growth: float = 2.0
    rho_max: float = 1e4
    tau: float = 0.8  # a round must cut the largest violation below tau x the last one's, else rho grows
    lr_decay: float = 1.0  # the primal network's learning rate x this after each round (1: constant)


def check_train_config(model: Mapping, key: str = "model") -> None:
    """Refuse, before any work, training settings no network can train with: ``hidden`` not a list
    of positive widths, an unknown ``activation`` or ``output``, ``lr`` <= 0, ``weight_decay`` < 0,
    ``batch_size``, ``max_epochs`` or ``patience`` < 1, ``val_frac`` outside [0, 1), a ``device``
    that is not ``auto``, ``cpu``, ``cuda[:N]`` or ``mps`` or that this torch cannot use (a GPU on a
    CPU-only build).  A :class:`ConfigError` names the key and the value."""
    hidden = list(model.get("hidden", []))
    if not hidden or not all(isinstance(h, int) and not isinstance(h, bool) and h >= 1 for h in hidden):
        raise ConfigError(f"{key}.hidden={hidden!r}: expected a list of hidden-layer widths, each an integer >= 1")
    checks.choice(f"{key}.activation", model.get("activation"), ACTIVATIONS)
    checks.choice(f"{key}.output", model.get("output"), OUTPUTS)
    checks.number(f"{key}.lr", model.get("lr"), lo=0, lo_open=True)
    checks.number(f"{key}.weight_decay", model.get("weight_decay", 0.0), lo=0)
    for k in ("batch_size", "max_epochs", "patience"):
        checks.integer(f"{key}.{k}", model.get(k), lo=1)
    checks.number(f"{key}.val_frac", model.get("val_frac"), lo=0, hi=1, hi_open=True)
    check_device(f"{key}.device", model.get("device"))


def check_device(key: str, device) -> None:
    """``device`` is ``auto`` or a torch device this machine's torch can use."""
    import re
    if device == "auto" or device == "cpu":
        return
    if not isinstance(device, str) or not re.fullmatch(r"cuda(:\d+)?|mps", device):
        raise ConfigError(f"{key}={device!r}: expected auto, cpu, cuda, cuda:N or mps")
    import torch
    if device.startswith("cuda"):
        n = torch.cuda.device_count() if torch.cuda.is_available() else 0
        index = int(device.split(":")[1]) if ":" in device else 0
        if index >= n:
            have = f"{n} GPU(s)" if n else "no GPU (a CPU-only torch build, or no CUDA device)"
            raise ConfigError(f"{key}={device!r}: this torch {torch.__version__} sees {have}; expected auto or cpu")
    elif not (getattr(torch.backends, "mps", None) and torch.backends.mps.is_available()):
        raise ConfigError(f"{key}={device!r}: this torch {torch.__version__} has no MPS device; expected auto or cpu")
