"""``acopfbench-report`` / ``python -m acopfbench.report [key=value ...]``: the paper's figures and
``REPORT.md`` (:mod:`acopfbench.reporting.paper_report`), the leaderboard ``LEADERBOARD.md``
with its figure (:mod:`acopfbench.reporting.leaderboard`) and the regime map ``REGIME_MAP.md``
with its figure (:mod:`acopfbench.reporting.regime_map`) from the tracked runs; ``report.kind``
picks which (``all``, ``paper``, ``leaderboard``, ``regime_map``); keys of ``conf/report.yaml``
(:class:`acopfbench.app.schema.ReportConfig`).
"""

from __future__ import annotations

import shlex
import sys

from acopfbench.core.threads import one_thread_per_process

KINDS = ("all", "paper", "leaderboard", "regime_map")


def _paper(cfg) -> None:
    from acopfbench.reporting.paper_report import generate
    r = cfg.report
    res = generate(cfg.tracking.uri, r.experiment, r.out_dir, r.sweep, n_boot=int(r.n_boot),
                   level=float(r.level), boot_seed=int(r.boot_seed))
    seeds = ", ".join(f"{n} with {k} seed{'s' * (k > 1)}" for k, n in sorted(res["seeds_per_point"].items()))
    print(f"[acopfbench.report] {res['runs']} runs, {res['points']} points ({seeds or 'none'}) -> "
          f"{res['report']} ({len(res['figures'])} figures)")


def _leaderboard(cfg, overrides: list[str]) -> None:
    from acopfbench.reporting.paper_report import generate_leaderboard
    r = cfg.report
    if not any(o.startswith("report.kind=") for o in overrides):
        overrides = [*overrides, "report.kind=leaderboard"]
    command = "acopfbench-report " + " ".join(shlex.quote(o) for o in overrides)
    res = generate_leaderboard(cfg.tracking.uri, r.experiment, r.out_dir, command, r.sweep, n_boot=int(r.n_boot),
                               level=float(r.level), boot_seed=int(r.boot_seed), min_seeds=int(r.min_seeds))
    print(f"[acopfbench.report] leaderboard: {res['runs']} runs, {res['cells']} cells, {res['missing']} missing "
          f"-> {res['report']}")


def _regime_map(cfg, overrides: list[str]) -> None:
    from acopfbench.reporting.regime_map import generate
    r = cfg.report
    overrides = [o for o in overrides if not o.startswith("report.kind=")] + ["report.kind=regime_map"]
    command = "acopfbench-report " + " ".join(shlex.quote(o) for o in overrides)
    res = generate(cfg.tracking.uri, r.experiment, r.out_dir, command, r.sweep, bins=r.bins, n_boot=int(r.n_boot),
                   level=float(r.level), boot_seed=int(r.boot_seed))
    if res["message"]:  # no run with a load factor: what to run, and REGIME_MAP.md says the same
        print(f"[acopfbench.report] regime map: {res['message']} -> {res['report']}")
    else:
        print(f"[acopfbench.report] regime map: {res['runs']} runs, {res['networks']} networks, {res['skipped']} "
              f"runs without a load factor left out -> {res['report']}")


def main() -> None:
    one_thread_per_process()  # before casadi, numpy or torch is loaded (acopfbench.core.threads)
    import hydra
    from omegaconf import DictConfig

    from acopfbench.app.schema import register
    register()

    from acopfbench.app.cli import CONFIG_PATH

    @hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="report")
    def _main(cfg: DictConfig):
        from hydra.core.hydra_config import HydraConfig

        from acopfbench.app.cli import EXIT_INPUT_ERROR, job_started, one_line
        from acopfbench.app.schema import ReportConfig
        from acopfbench.app.settings import check_known_keys
        from acopfbench.core.errors import ConfigError, InputError
        from acopfbench.reporting.intervals import check_report_settings
        from acopfbench.reporting.regime_map import check_bins
        job_started()
        r = cfg.report
        try:
            check_known_keys(cfg, ReportConfig)
            check_report_settings(n_boot=r.n_boot, level=r.level, boot_seed=r.boot_seed)
            check_bins(r.bins)
            kind = str(r.kind)
            if kind not in KINDS:
                raise ConfigError(f"report.kind={kind}: expected one of {', '.join(KINDS)}")
            if kind in ("all", "paper"):
                _paper(cfg)
            if kind in ("all", "leaderboard"):
                _leaderboard(cfg, list(HydraConfig.get().overrides.task))
            if kind in ("all", "regime_map"):
                _regime_map(cfg, list(HydraConfig.get().overrides.task))
        except InputError as exc:  # one line, and Hydra adds no "Error executing job"
            print(f"acopfbench-report: error: {one_line(exc)}", file=sys.stderr)
            raise SystemExit(EXIT_INPUT_ERROR) from None

    from acopfbench.app.cli import run_entry
    from acopfbench.app.schema import ReportConfig
    run_entry(_main, "acopfbench-report", ReportConfig)


if __name__ == "__main__":
    sys.exit(main())
