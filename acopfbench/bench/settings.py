"""The run settings checked before any work: the values of a composed run config that no run can
serve, refused with the key, the value and what is expected."""

from __future__ import annotations

from acopfbench.core.errors import ConfigError
from acopfbench.data.spec import check_count
from acopfbench.data.trainset import check_local_frac, check_test_frac, min_samples
from acopfbench.opf.start import BASELINE_KINDS


def check_run_settings(cfg, n_samples: int | None = None) -> None:
    """Refuse, before any work, settings no run can serve: ``local_frac`` outside [0, 1],
    ``data.test_frac`` outside (0, 1), ``data.shard_size`` < 1, a ``solver.baselines`` entry that
    is no baseline start (:data:`acopfbench.opf.start.BASELINE_KINDS`), and (given the resolved size)
    ``data.n_samples`` too small for a training and a test split.  Raises :class:`ConfigError`
    naming the key, the value and what is expected."""
    check_local_frac(cfg.local_frac)
    tf = check_test_frac(cfg.data.test_frac)
    check_count("data.shard_size", cfg.data.shard_size)
    bad = [b for b in (cfg.solver.baselines or []) if b not in BASELINE_KINDS]
    if bad:
        raise ConfigError(f"solver.baselines={list(cfg.solver.baselines)}: {bad[0]!r} is no paired baseline; "
                          f"expected a list of {', '.join(BASELINE_KINDS)}")
    if n_samples is not None:
        need = min_samples(tf)
        if int(n_samples) < need:
            raise ConfigError(
                f"data.n_samples={n_samples}: too few loads for a training and a test split with "
                f"data.test_frac={tf} (round({tf} * n) test loads, the rest training); expected "
                f"data.n_samples >= {need}")
