# @package _global_
# Reduced regression sweep (tests/test_regression.py runs the same settings in-process):
#   python -m acopfbench -m experiment=ci method=lagrangian,baker2020 local_frac=0.0,1.0
# (the baseline's Baker numbers use the paper's mapping: add method.output_map=bounds for baker2020)
case: "22"
data:
  n_samples: 300
  certificate: false
  lagrangian_variants: [faithful]
model:
  max_epochs: 200
