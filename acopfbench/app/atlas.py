"""``python -m acopfbench.atlas [key=value ...]``: ``reports/ATLAS.md`` and its figure from the runs
of ``experiment=atlas`` (:mod:`acopfbench.reporting.atlas_table`); keys of
:class:`acopfbench.app.schema.AtlasConfig`.  A bad argument or an empty selection: one line, exit 2.
"""

from __future__ import annotations

import logging
import sys

from acopfbench.app.cli import print_input_error, EXIT_INPUT_ERROR
from acopfbench.app.schema import AtlasConfig
from acopfbench.core.errors import ConfigError, InputError
from acopfbench.core.threads import one_thread_per_process


def parse_args(argv: list[str]) -> AtlasConfig:
    """``key=value`` overrides of :class:`AtlasConfig`; an unknown key or a bad value is a
    :class:`ConfigError` naming it."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException
    base = OmegaConf.structured(AtlasConfig)
    bad = [a for a in argv if "=" not in a]
    if bad:
        raise ConfigError(f"acopfbench.atlas: expected key=value overrides, got {' '.join(bad)!r} "
                          f"(keys: tracking.uri, tracking.experiment, report.sweep, report.out_dir, certify)")
    try:
        cfg = OmegaConf.merge(base, OmegaConf.from_dotlist(argv))
    except OmegaConfBaseException as exc:
        raise ConfigError(f"acopfbench.atlas: {exc}".splitlines()[0]) from None
    return OmegaConf.to_object(cfg)


def main(argv: list[str] | None = None) -> int:
    one_thread_per_process()  # before casadi, numpy or torch is loaded (acopfbench.core.threads)
    argv = sys.argv[1:] if argv is None else argv
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__.strip())
        return 0
    logging.basicConfig(level=logging.INFO, format="[%(asctime)s][%(name)s][%(levelname)s] - %(message)s")
    from acopfbench.reporting.atlas_table import generate
    try:
        print(generate(parse_args(argv), argv))
    except InputError as exc:
        print_input_error(exc)
        return EXIT_INPUT_ERROR
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
