"""Export a labelled dataset as a self-contained folder others can use without acopfbench.

    acopfbench-export case=22 data.n_samples=60 export.dir=shared/case22   (or python -m acopfbench.export ...)

Uses the same configuration as the runs and ``build_data`` (``conf/config.yaml``), so the same
overrides find the same cached dataset (building it where absent); the fixed splits are the run's
(``seed``, ``data.test_frac``, ``model.val_frac``).  Writes the folder of
:mod:`acopfbench.data.export` (data card, Croissant, SHA256SUMS, the network file, Parquet per table
and split, check_labels.py) and prints a JSON summary: folder, key, rows per table and split, file
count and bytes, time, and ``sha256sums_sha256``, the SHA-256 of the folder's ``SHA256SUMS``: pin it
with ``data.source_sha256=<digest>`` beside ``data.source=<folder>`` (the import then refuses any
other folder).  An ``export.dir`` that holds anything but an earlier export is refused.  Bad input
(any :class:`~acopfbench.core.errors.InputError`) exits with status 2 and one line ``error: ...`` on
stderr.
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from acopfbench.app.cli import CONFIG_PATH
from acopfbench.app.schema import register
from acopfbench.core.threads import one_thread_per_process

register()


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="config")
def main(cfg: DictConfig):
    one_thread_per_process()  # before casadi, numpy or torch is loaded (acopfbench.core.threads)
    import sys

    from acopfbench.app.cli import with_case
    rc = with_case(cfg.case, lambda net: _export(cfg, net))
    if rc:
        sys.exit(rc)  # one line printed; Hydra lets SystemExit through without printing anything


def exporting_software() -> dict:
    """The exporting environment the card records: package versions, IPOPT, the git commit."""
    from acopfbench.core.versions import dataset_software
    from acopfbench.tracking.provenance import git_commit, git_dirty
    out = {**dataset_software(), "commit": git_commit()}
    dirty = git_dirty()
    if dirty is not None:
        out["commit_dirty"] = dirty
    return out


def _export(cfg, net) -> int:
    """Build (or read) the run's dataset of ``net``, export it to ``export.dir`` and print the summary."""
    import json
    import time

    from acopfbench.bench.run_data import get_dataset
    from acopfbench.core.errors import ConfigError
    from pathlib import Path

    from acopfbench.data.export import ExportSettings, check_export_dir, export_dataset
    if not cfg.export.dir:
        raise ConfigError("export.dir is not set: give the folder to write, e.g. export.dir=exports/case22")
    if cfg.data.get("source"):
        raise ConfigError(f"data.source={cfg.data.source}: that is an exported folder already; export from the "
                          f"cache (drop data.source)")
    settings = ExportSettings(seed=int(cfg.seed), test_frac=float(cfg.data.test_frac),
                              val_frac=float(cfg.model.val_frac), license=str(cfg.export.license),
                              version=str(cfg.export.version), rows_per_file=int(cfg.export.rows_per_file))
    check_export_dir(Path(str(cfg.export.dir)))  # refused before a dataset is built for it
    from acopfbench.bench.settings import check_run_settings
    check_run_settings(cfg)  # the data settings (no method runs, so its values are not checked)
    spec, ds = get_dataset(cfg, net, progress=cfg.progress)
    t0 = time.perf_counter()
    info = export_dataset(ds, net, cfg.export.dir, settings, exporting_software())
    out = {"dir": str(cfg.export.dir), "case": net.name, "key": spec.key(), "dataset_build_time_s": ds.build_time_s,
           "export_time_s": time.perf_counter() - t0, "files": len(info["files"]),
           "bytes": sum(f["bytes"] for f in info["files"].values()), "rows": info["counts"],
           "sha256sums_sha256": info["sha256sums_sha256"]}
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    main()
