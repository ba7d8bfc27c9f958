"""The ``data`` settings' checks and the split sizes, without pandas or the solver stack (the entry
points check a run's settings before anything heavy is imported)."""

from __future__ import annotations

import math

import numpy as np

from acopfbench.core.errors import ConfigError

#: ``data.lagrangian_solve``: ``flat`` (every target from the fixed flat start) or ``continuation``.
LAGRANGIAN_SOLVES = ("flat", "continuation")

#: How :func:`acopfbench.data.trainset.training_set` meets a ``local_frac`` that the training samples with a strictly local
#: solution cannot serve: ``shrink`` keeps the share exact on a smaller training set (samples
#: without a local solution left out: the paper's sampler, with which every committed result was
#: made); ``keep`` keeps every training sample and labels local every one that has a local
#: solution, the share achieved below the one asked (the wide samplers' default, where a local
#: optimum may exist on a part of the load range only).  Both warn and record
#: ``local_frac_achieved``.
LOCAL_SHORTFALL = ("shrink", "keep")

#: The values of ``data.certificate`` (besides false and the legacy true).
CERTIFICATE_CHOICES = ("soc", "sdp")


def check_count(key: str, value) -> int:
    """``data.n_samples`` or ``data.shard_size`` (``key``): an integer >= 1, else :class:`ConfigError`."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ConfigError(f"{key}={value!r}: must be an integer >= 1 (the number of load samples"
                          f"{' per Parquet shard' if key == 'data.shard_size' else ''})")
    return int(value)


def certificate_choice(value) -> bool | str:
    """``data.certificate`` normalised: "soc" or "sdp" (rigorous), False (none), True (legacy,
    not rigorous); a :class:`ConfigError` naming the key and the valid values otherwise."""
    if value is None or isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, str):
        v = value.strip().lower()
        if v in CERTIFICATE_CHOICES:
            return v
        if v in ("false", "none", "off", "no", ""):
            return False
        if v in ("true", "soc_ipopt"):
            return True
    raise ConfigError(f"data.certificate={value!r}: expected one of {', '.join(CERTIFICATE_CHOICES)} (a rigorous "
                      f"lower bound per sample), false (none) or true (the legacy IPOPT SOC bound, not rigorous)")


def _sizes(n: int, test_frac: float) -> tuple[int, int]:
    n_test = int(round(test_frac * n))
    return n - n_test, n_test


def min_samples(test_frac: float) -> int:
    """The fewest samples whose split at ``test_frac`` leaves at least one training and one test
    sample (``n_test = round(test_frac * n)``)."""
    n = max(2, math.floor(0.5 / max(min(test_frac, 1 - test_frac), 1e-12)) - 1)
    while min(_sizes(n, test_frac)) < 1:
        n += 1
    return n


def check_local_frac(value) -> float:
    """``local_frac`` as a float, or :class:`ConfigError` outside [0, 1]."""
    if not 0.0 <= float(value) <= 1.0:
        raise ConfigError(f"local_frac={value}: expected a share in [0, 1] "
                          "(the fraction of training loads labelled with a strictly local solution)")
    return float(value)


def check_test_frac(value) -> float:
    """``data.test_frac`` as a float, or :class:`ConfigError` outside (0, 1)."""
    if not 0.0 < float(value) < 1.0:
        raise ConfigError(f"data.test_frac={value!r}: expected a share in (0, 1) "
                          "(the share of samples held out for testing)")
    return float(value)
