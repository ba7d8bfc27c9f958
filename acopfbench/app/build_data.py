"""Pre-build a labelled dataset explicitly (runs build it on demand otherwise).

    python -m acopfbench.build_data case=118 [data.n_samples=1900] [parallel.n_jobs=2]

Uses the same configuration as the runs (``conf/config.yaml``), so the dataset lands under the same
cache key a run of that case will look for.  Prints the dataset's summary as JSON: every branch's
ok / failed / vanished counts, the certified share and the build time; with ``data.test_sampler``
the test loads' own dataset too (``test_dataset``: its path, key, build time and counts).
Unreadable or invalid input (any :class:`acopfbench.core.errors.InputError`: case file,
configuration, dataset) exits with status 2 and one line ``error: ...`` on stderr.
"""

from __future__ import annotations

import hydra  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

from acopfbench.app.cli import CONFIG_PATH  # noqa: E402
from acopfbench.app.schema import register  # noqa: E402
from acopfbench.core.threads import one_thread_per_process

register()


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="config")
def _main(cfg: DictConfig):
    one_thread_per_process()  # before casadi, numpy or torch is loaded (also in a launcher's worker)
    import sys

    from acopfbench.app.cli import EXIT_INPUT_ERROR, job_started, print_input_error, with_case
    from acopfbench.app.settings import check_run_config
    from acopfbench.core.errors import InputError
    job_started()
    try:
        check_run_config(cfg)  # every setting, before the case is read or any dataset built
    except InputError as exc:
        print_input_error(exc)
        sys.exit(EXIT_INPUT_ERROR)
    rc = with_case(cfg.case, lambda net: _build(cfg, net), modify=cfg.get("modify"))
    if rc:
        sys.exit(rc)  # one line printed; Hydra lets SystemExit through without printing anything


def main() -> None:
    """The ``acopfbench-build-data`` console script (Hydra's refusal of an override: one line, exit 2)."""
    one_thread_per_process()  # before casadi, numpy or torch is loaded (acopfbench.core.threads)
    from acopfbench.app.cli import run_entry
    from acopfbench.app.schema import RunConfig
    run_entry(_main, "acopfbench-build-data", RunConfig)


def _build(cfg, net) -> int:
    """Build (or read) the run's dataset of ``net`` (and the test loads' own, ``data.test_sampler``)
    and print its summary as JSON."""

    from acopfbench.bench.run_data import get_dataset, get_ood_dataset
    from acopfbench.core.jsonout import to_json
    spec, ds = get_dataset(cfg, net, progress=cfg.progress)
    out = {"case": net.name, "status": "built", "path": ds.path, "key": spec.key(), "build_time_s": ds.build_time_s,
           "warnings": list(net.warnings), **ds.summary()}
    ood = get_ood_dataset(cfg, net, spec, progress=cfg.progress)
    if ood is not None:
        test_spec, test_ds = ood
        out["test_dataset"] = {"path": test_ds.path, "key": test_spec.key(), "build_time_s": test_ds.build_time_s,
                               **test_ds.summary()}
    print(to_json(out, indent=2))
    return 0

if __name__ == "__main__":
    main()
