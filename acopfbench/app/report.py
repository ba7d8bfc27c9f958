"""``acopfbench-report`` / ``python -m acopfbench.report [key=value ...]``: the paper's figures and
``REPORT.md`` (:mod:`acopfbench.reporting.paper_report`) and the leaderboard ``LEADERBOARD.md``
with its figure (:mod:`acopfbench.reporting.leaderboard`) from the tracked runs; ``report.kind``
picks which (``all``, ``paper``, ``leaderboard``); keys of ``conf/report.yaml``
(:class:`acopfbench.app.schema.ReportConfig`).
"""

from __future__ import annotations

import shlex
import sys

from acopfbench.reporting.paper_report import generate, generate_leaderboard

KINDS = ("all", "paper", "leaderboard")


def _paper(cfg) -> None:
    r = cfg.report
    res = generate(cfg.tracking.uri, r.experiment, r.out_dir, r.sweep, n_boot=int(r.n_boot),
                   level=float(r.level), boot_seed=int(r.boot_seed))
    seeds = ", ".join(f"{n} with {k} seed{'s' * (k > 1)}" for k, n in sorted(res["seeds_per_point"].items()))
    print(f"[acopfbench.report] {res['runs']} runs, {res['points']} points ({seeds or 'none'}) -> "
          f"{res['report']} ({len(res['figures'])} figures)")


def _leaderboard(cfg, overrides: list[str]) -> None:
    r = cfg.report
    if not any(o.startswith("report.kind=") for o in overrides):
        overrides = [*overrides, "report.kind=leaderboard"]
    command = "acopfbench-report " + " ".join(shlex.quote(o) for o in overrides)
    res = generate_leaderboard(cfg.tracking.uri, r.experiment, r.out_dir, command, r.sweep, n_boot=int(r.n_boot),
                               level=float(r.level), boot_seed=int(r.boot_seed), min_seeds=int(r.min_seeds))
    print(f"[acopfbench.report] leaderboard: {res['runs']} runs, {res['cells']} cells, {res['missing']} missing "
          f"-> {res['report']}")


def main() -> None:
    import hydra
    from omegaconf import DictConfig

    from acopfbench.app.schema import register
    register()

    from acopfbench.app.cli import CONFIG_PATH

    @hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="report")
    def _main(cfg: DictConfig):
        from hydra.core.hydra_config import HydraConfig

        from acopfbench.core.errors import ConfigError
        kind = str(cfg.report.kind)
        if kind not in KINDS:
            raise ConfigError(f"report.kind={kind}: expected one of {', '.join(KINDS)}")
        if kind in ("all", "paper"):
            _paper(cfg)
        if kind in ("all", "leaderboard"):
            _leaderboard(cfg, list(HydraConfig.get().overrides.task))

    from acopfbench.app.cli import run_entry
    run_entry(_main, "acopfbench-report")


if __name__ == "__main__":
    sys.exit(main())
