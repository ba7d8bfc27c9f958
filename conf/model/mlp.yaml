# 2 hidden layers, ReLU, linear output (the paper); baker2020 switches to sigmoid everywhere
hidden: [256, 256]
activation: relu
output: linear
lr: 1.0e-3
batch_size: 64
max_epochs: 400
patience: 30
val_frac: 0.1
device: auto
seed: ${seed}   # the run's seed (recorded as such in each job's config.yaml)
