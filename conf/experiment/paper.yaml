# @package _global_
# The paper's grid (section V): python -m acopfbench -m experiment=paper
# 22-bus: local_frac in {0, .25, .5, .75, 1} x {lagrangian, baker2020}; 118-bus: {.5, .75, 1} x both;
# 39-bus timing: lagrangian, lagrangian_relabel, random, flat (200 test loads of 2000 samples).
# A union of three Cartesian blocks, which Hydra's basic sweeper cannot express: the grid sweeper
# (acopfbench/tracking/grid_sweeper.py) makes each point of `grid` one job whose overrides are the point's own
# values (case=118 method=lagrangian local_frac=0.75), so every job's .hydra/config.yaml is what it
# ran. Select points with the grid's keys: -m experiment=paper case=118 (or grid_point=10,11).
# Baker's points use the paper's output mapping (method.output_map=bounds), as the committed
# reports/ were made; the default mapping (labels) is the fair one for unbounded generators.
# The Lagrangian targets from the flat start (data.lagrangian_solve=flat), as the committed reports/
# were made; the 118-bus default is the continuation solve (benchmarks/RESULTS_dataset.md).
# The base discovery (data.discovery.escalate_below=-1: two 118-bus branches), as the committed reports/
# were made; the datasets' default, the escalated discovery, gives case118mod its third optimum (the
# paper's three): data.discovery.escalate_below=0.8 on the command line.
# One job alone: python -m acopfbench experiment=paper case=118 method=lagrangian local_frac=0.75
data:
  lagrangian_solve: flat
  discovery:
    escalate_below: -1.0
grid:
  - {case: "22", method: lagrangian, local_frac: 0.0}
  - {case: "22", method: lagrangian, local_frac: 0.25}
  - {case: "22", method: lagrangian, local_frac: 0.5}
  - {case: "22", method: lagrangian, local_frac: 0.75}
  - {case: "22", method: lagrangian, local_frac: 1.0}
  - {case: "22", method: baker2020, local_frac: 0.0, method.output_map: bounds}
  - {case: "22", method: baker2020, local_frac: 0.25, method.output_map: bounds}
  - {case: "22", method: baker2020, local_frac: 0.5, method.output_map: bounds}
  - {case: "22", method: baker2020, local_frac: 0.75, method.output_map: bounds}
  - {case: "22", method: baker2020, local_frac: 1.0, method.output_map: bounds}
  - {case: "118", method: lagrangian, local_frac: 0.5}
  - {case: "118", method: lagrangian, local_frac: 0.75}
  - {case: "118", method: lagrangian, local_frac: 1.0}
  - {case: "118", method: baker2020, local_frac: 0.5, method.output_map: bounds}
  - {case: "118", method: baker2020, local_frac: 0.75, method.output_map: bounds}
  - {case: "118", method: baker2020, local_frac: 1.0, method.output_map: bounds}
  - {case: "39", method: lagrangian, local_frac: 0.0}
  - {case: "39", method: lagrangian_relabel, local_frac: 0.0}
  - {case: "39", method: random, local_frac: 0.0}
  - {case: "39", method: flat, local_frac: 0.0}
hydra:
  sweeper:
    _target_: hydra_plugins.acopfbench_sweeper.GridSweeper   # acopfbench/tracking/grid_sweeper.py
