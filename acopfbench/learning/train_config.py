"""The networks' architecture and training settings (no torch import: the configuration layer reads
it to build the ``model`` group's schema)."""

from __future__ import annotations

from dataclasses import dataclass, field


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
