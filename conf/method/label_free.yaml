name: label_free
# a network trained on the ACOPF objective plus the violations of its AC equations and limits, no
# solver label (acopfbench/learning/self_supervised.py); the network is the model group's
loss: primal_dual   # primal_dual (augmented Lagrangian, dual network: Park & Van Hentenryck 2023) | penalty
rounds: 10          # outer rounds (dual update and penalty growth after each)
rho: 10.0           # initial penalty weight
rho_growth: 2.0     # rho x this after a round that did not cut the largest violation below 0.8 x
epochs: 200        # over all rounds (null: model.max_epochs)
batch_size: 64     # (null: model.batch_size)
