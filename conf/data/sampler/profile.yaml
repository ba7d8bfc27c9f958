# A series of aggregate load (CSV or Parquet, one numeric column, or name it with column), min-max
# scaled into [l, u], or with u: max_feasible into [(1 - r) u*, u*], u* the largest global load
# scaling at which the ACOPF is still feasible (bisection from the nominal optimum, recorded in the
# dataset's meta; gridfm-datakit's scheme). Sample k takes entry k (modulo the series' length),
# times per-bus noise U[1 - sigma, 1 + sigma].
name: profile
file: null     # null: the example profile shipped with acopfbench (acopfbench/data/profiles/example_daily.csv)
column: null   # null: the file's one numeric column
l: 0.8
u: 1.2         # a number, or max_feasible
r: 0.4         # with u: max_feasible, the profile spans [(1 - r) u*, u*]
sigma: 0.05
