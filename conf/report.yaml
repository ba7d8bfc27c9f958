# python -m acopfbench.report tracking.uri=sqlite:///runs/mlflow.db report.out_dir=reports [report.sweep=<parent id>]
# [report.kind=leaderboard]: LEADERBOARD.md only; [report.kind=regime_map]: REGIME_MAP.md only
defaults:
  - base_report
  - _self_
tracking:
  uri: sqlite:///runs/mlflow.db
  experiment: acopfbench
report:
  out_dir: reports
  experiment: acopfbench
  sweep: null     # sweep parent run ids (or names, or id prefixes), comma-separated: only their runs
  n_boot: 1000    # bootstrap replicates of every interval over seeds and test loads (acopfbench/reporting/intervals.py)
  level: 0.95     # the intervals' confidence level
  boot_seed: 0    # the bootstrap's seed: the same runs give the same report
  kind: all       # all | paper (REPORT.md, figures) | leaderboard (LEADERBOARD.md, fig_leaderboard) | regime_map (REGIME_MAP.md, regime_map)
  min_seeds: 5    # the leaderboard marks a cell with fewer seeds and lists it as missing
  bins: 8         # the regime map's equal-width load-factor bins per network
hydra:
  run:
    dir: runs/report/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
  output_subdir: null
