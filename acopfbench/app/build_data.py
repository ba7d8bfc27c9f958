"""Pre-build a labelled dataset explicitly (runs build it on demand otherwise).

    python -m acopfbench.build_data case=118 [data.n_samples=1900] [parallel.n_jobs=2]

Uses the same configuration as the runs (``conf/config.yaml``), so the dataset lands under the same
cache key a run of that case will look for.  Prints the dataset's summary as JSON: every branch's
ok / failed / vanished counts, the certified share and the build time.  Unreadable or invalid input
(any :class:`acopfbench.core.errors.InputError`: case file, configuration, dataset) exits with status 2
and one line ``error: ...`` on stderr.
"""

from __future__ import annotations

import hydra  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

from acopfbench.app.cli import CONFIG_PATH  # noqa: E402
from acopfbench.app.schema import register  # noqa: E402

register()


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="config")
def main(cfg: DictConfig):
    import sys

    from acopfbench.app.cli import with_case
    rc = with_case(cfg.case, lambda net: _build(cfg, net))
    if rc:
        sys.exit(rc)  # one line printed; Hydra lets SystemExit through without printing anything


def _build(cfg, net) -> int:
    """Build (or read) the run's dataset of ``net`` and print its summary as JSON."""
    import json

    from acopfbench.bench.run_data import get_dataset
    spec, ds = get_dataset(cfg, net, progress=cfg.progress)
    out = {"case": net.name, "path": ds.path, "key": spec.key(), "build_time_s": ds.build_time_s, **ds.summary()}
    print(json.dumps(out, indent=2, default=str))
    return 0

if __name__ == "__main__":
    main()
