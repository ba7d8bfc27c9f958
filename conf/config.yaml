# acopfbench primary config: `python -m acopfbench method=lagrangian case=118 local_frac=1.0`
defaults:
  - base_config          # structured schema (acopfbench/app/schema.py): typos fail at start-up
  - method: lagrangian   # a file of conf/method/ (a built-in method: acopfbench/learning/methods/) or a plugin's
  - model: mlp           # the networks' architecture and training
  - data: default        # dataset size, load variation, Lagrangian variants, certificate, cache
  - solver: ipopt        # IPOPT options shared by every final solve and its paired baselines
  - tracking: mlflow     # sqlite:///runs/mlflow.db
  - parallel: local      # joblib processes (or dask)
  - _self_
  - experiment: null

case: "22"        # bundled name (22, 39, 118, case22loop, case39, case118mod) or a MATPOWER .m path
local_frac: 0.0   # share of training samples labelled with a strictly local solution
seed: 0           # training split, local-label choice, network initialisation, random starts

# the paper's sizes and load variations, used where data.n_samples / data.variation are null
case_defaults:
  case22loop: {n_samples: 4000, variation: 0.01}
  case118mod: {n_samples: 1900, variation: 0.005, lagrangian_solve: continuation}
  case39: {n_samples: 2000, variation: 0.01}
# ... and those of any other network (a MATPOWER file given by path)
other_case_defaults: {n_samples: 1000, variation: 0.01}

hydra:
  run:
    dir: runs/${now:%Y-%m-%d}/${now:%H-%M-%S}-${method.name}
  sweep:
    dir: runs/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    name: acopfbench   # Hydra's job log is <run dir>/acopfbench.log, whatever the entry point
    chdir: false
  help:
    app_name: acopfbench
  callbacks:
    sweep_tracking:
      _target_: acopfbench.tracking.sweep_parent.SweepCallback
