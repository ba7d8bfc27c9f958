# @package _global_
# The wide regimes (issue 29): python -m acopfbench -m experiment=wide seed=0,1,2,3,4
# Every method of the suite on PGLearn's glocal draw (alpha ~ U[0.8, 1.2] times per-bus
# LogNormal(-sigma^2/2, sigma), sigma 0.15: its 1354-bus config) on case22loop, case39 and
# case118mod, on case118mod under gridfm-datakit's profile regime (the example profile scaled into
# [(1 - 0.4) u*, u*], u* the loadability found by bisection), and the starts that scale on
# pglib_opf_case1354_pegase. local_frac 0, 0.5 and 1 where a strictly local optimum exists (22, 118),
# 0 elsewhere; the methods that train on no labels (flat, default, oracle, label_free) at 0 only.
# Each sample labelled from every start (data.random_starts null: 0 random for a wide sampler), wide
# samples without an optimum recorded as infeasible / failed and left out of training and evaluation;
# data.local_shortfall null: keep (every training sample with a local optimum labelled local, the
# share achieved logged). Select points as for experiment=paper: case=118, grid_point=..., method=...
# One job: python -m acopfbench experiment=wide case=22 method=lagrangian local_frac=0.5
defaults:
  - override /data/sampler: glocal

grid:
  # 22-bus under glocal
  - {case: "22", method: flat, local_frac: 0.0}
  - {case: "22", method: default, local_frac: 0.0}
  - {case: "22", method: oracle, local_frac: 0.0}
  - {case: "22", method: label_free, local_frac: 0.0}
  - {case: "22", method: nearest_neighbour, local_frac: 0.0}
  - {case: "22", method: nearest_neighbour, local_frac: 0.5}
  - {case: "22", method: nearest_neighbour, local_frac: 1.0}
  - {case: "22", method: regression, local_frac: 0.0}
  - {case: "22", method: regression, local_frac: 0.5}
  - {case: "22", method: regression, local_frac: 1.0}
  - {case: "22", method: regression_pd, local_frac: 0.0}
  - {case: "22", method: regression_pd, local_frac: 0.5}
  - {case: "22", method: regression_pd, local_frac: 1.0}
  - {case: "22", method: baker2020, local_frac: 0.0}
  - {case: "22", method: baker2020, local_frac: 0.5}
  - {case: "22", method: baker2020, local_frac: 1.0}
  - {case: "22", method: lagrangian, local_frac: 0.0}
  - {case: "22", method: lagrangian, local_frac: 0.5}
  - {case: "22", method: lagrangian, local_frac: 1.0}
  - {case: "22", method: lagrangian_relabel, local_frac: 0.0}
  - {case: "22", method: lagrangian_relabel, local_frac: 0.5}
  - {case: "22", method: lagrangian_relabel, local_frac: 1.0}
  # 39-bus under glocal
  - {case: "39", method: flat, local_frac: 0.0}
  - {case: "39", method: default, local_frac: 0.0}
  - {case: "39", method: oracle, local_frac: 0.0}
  - {case: "39", method: label_free, local_frac: 0.0}
  - {case: "39", method: nearest_neighbour, local_frac: 0.0}
  - {case: "39", method: regression, local_frac: 0.0}
  - {case: "39", method: regression_pd, local_frac: 0.0}
  - {case: "39", method: baker2020, local_frac: 0.0}
  - {case: "39", method: lagrangian, local_frac: 0.0}
  - {case: "39", method: lagrangian_relabel, local_frac: 0.0}
  # 118-bus under glocal
  - {case: "118", method: flat, local_frac: 0.0}
  - {case: "118", method: default, local_frac: 0.0}
  - {case: "118", method: oracle, local_frac: 0.0}
  - {case: "118", method: label_free, local_frac: 0.0}
  - {case: "118", method: nearest_neighbour, local_frac: 0.0}
  - {case: "118", method: nearest_neighbour, local_frac: 0.5}
  - {case: "118", method: nearest_neighbour, local_frac: 1.0}
  - {case: "118", method: regression, local_frac: 0.0}
  - {case: "118", method: regression, local_frac: 0.5}
  - {case: "118", method: regression, local_frac: 1.0}
  - {case: "118", method: regression_pd, local_frac: 0.0}
  - {case: "118", method: regression_pd, local_frac: 0.5}
  - {case: "118", method: regression_pd, local_frac: 1.0}
  - {case: "118", method: baker2020, local_frac: 0.0}
  - {case: "118", method: baker2020, local_frac: 0.5}
  - {case: "118", method: baker2020, local_frac: 1.0}
  - {case: "118", method: lagrangian, local_frac: 0.0}
  - {case: "118", method: lagrangian, local_frac: 0.5}
  - {case: "118", method: lagrangian, local_frac: 1.0}
  - {case: "118", method: lagrangian_relabel, local_frac: 0.0}
  - {case: "118", method: lagrangian_relabel, local_frac: 0.5}
  - {case: "118", method: lagrangian_relabel, local_frac: 1.0}
  # 118-bus under profile, u = max_feasible (gridfm-datakit's regime)
  - {case: "118", method: flat, local_frac: 0.0, "data/sampler": profile, data.sampler.u: max_feasible}
  - {case: "118", method: default, local_frac: 0.0, "data/sampler": profile, data.sampler.u: max_feasible}
  - {case: "118", method: oracle, local_frac: 0.0, "data/sampler": profile, data.sampler.u: max_feasible}
  - {case: "118", method: label_free, local_frac: 0.0, "data/sampler": profile, data.sampler.u: max_feasible}
  - {case: "118", method: nearest_neighbour, local_frac: 0.0, "data/sampler": profile, data.sampler.u: max_feasible}
  - {case: "118", method: nearest_neighbour, local_frac: 0.5, "data/sampler": profile, data.sampler.u: max_feasible}
  - {case: "118", method: nearest_neighbour, local_frac: 1.0, "data/sampler": profile, data.sampler.u: max_feasible}
  - {case: "118", method: regression, local_frac: 0.0, "data/sampler": profile, data.sampler.u: max_feasible}
  - {case: "118", method: regression, local_frac: 0.5, "data/sampler": profile, data.sampler.u: max_feasible}
  - {case: "118", method: regression, local_frac: 1.0, "data/sampler": profile, data.sampler.u: max_feasible}
  - {case: "118", method: regression_pd, local_frac: 0.0, "data/sampler": profile, data.sampler.u: max_feasible}
  - {case: "118", method: regression_pd, local_frac: 0.5, "data/sampler": profile, data.sampler.u: max_feasible}
  - {case: "118", method: regression_pd, local_frac: 1.0, "data/sampler": profile, data.sampler.u: max_feasible}
  - {case: "118", method: baker2020, local_frac: 0.0, "data/sampler": profile, data.sampler.u: max_feasible}
  - {case: "118", method: baker2020, local_frac: 0.5, "data/sampler": profile, data.sampler.u: max_feasible}
  - {case: "118", method: baker2020, local_frac: 1.0, "data/sampler": profile, data.sampler.u: max_feasible}
  - {case: "118", method: lagrangian, local_frac: 0.0, "data/sampler": profile, data.sampler.u: max_feasible}
  - {case: "118", method: lagrangian, local_frac: 0.5, "data/sampler": profile, data.sampler.u: max_feasible}
  - {case: "118", method: lagrangian, local_frac: 1.0, "data/sampler": profile, data.sampler.u: max_feasible}
  - {case: "118", method: lagrangian_relabel, local_frac: 0.0, "data/sampler": profile, data.sampler.u: max_feasible}
  - {case: "118", method: lagrangian_relabel, local_frac: 0.5, "data/sampler": profile, data.sampler.u: max_feasible}
  - {case: "118", method: lagrangian_relabel, local_frac: 1.0, "data/sampler": profile, data.sampler.u: max_feasible}
  # 1354-bus under glocal: discovery from the flat start only, no Lagrangian-trained methods (their targets at 1354 buses: issue 29)
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/pglib-large/pglib_opf_case1354_pegase.m", method: flat, local_frac: 0.0, data.discovery.n_gaussian: 0, data.discovery.n_uniform: 0, data.discovery.windings: [], data.discovery.escalate_below: -1.0, data.n_samples: 2000}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/pglib-large/pglib_opf_case1354_pegase.m", method: default, local_frac: 0.0, data.discovery.n_gaussian: 0, data.discovery.n_uniform: 0, data.discovery.windings: [], data.discovery.escalate_below: -1.0, data.n_samples: 2000}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/pglib-large/pglib_opf_case1354_pegase.m", method: oracle, local_frac: 0.0, data.discovery.n_gaussian: 0, data.discovery.n_uniform: 0, data.discovery.windings: [], data.discovery.escalate_below: -1.0, data.n_samples: 2000}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/pglib-large/pglib_opf_case1354_pegase.m", method: nearest_neighbour, local_frac: 0.0, data.discovery.n_gaussian: 0, data.discovery.n_uniform: 0, data.discovery.windings: [], data.discovery.escalate_below: -1.0, data.n_samples: 2000}
  - {case: "${oc.env:ACOPFBENCH_CASES,../shared/cases}/pglib-large/pglib_opf_case1354_pegase.m", method: regression_pd, local_frac: 0.0, data.discovery.n_gaussian: 0, data.discovery.n_uniform: 0, data.discovery.windings: [], data.discovery.escalate_below: -1.0, data.n_samples: 2000}
hydra:
  sweeper:
    _target_: hydra_plugins.acopfbench_sweeper.GridSweeper   # acopfbench/tracking/grid_sweeper.py
