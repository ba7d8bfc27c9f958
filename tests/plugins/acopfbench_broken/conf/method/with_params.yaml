name: with_params
params:
  k: 2
