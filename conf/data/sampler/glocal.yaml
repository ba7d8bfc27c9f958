# PGLearn's "glocal" sampler: a global factor alpha ~ U[l, u] for the whole network times a per-bus
# factor eta_i ~ LogNormal(-sigma^2/2, sigma) (noise: lognormal) or U[1 - sigma, 1 + sigma]
# (noise: uniform); P and Q of a load scaled by the same factor. Defaults: PGLearn's 1354-bus config.
#   acopfbench data/sampler=glocal data.sampler.l=0.8 data.sampler.u=1.2 ...
name: glocal
l: 0.8
u: 1.2
sigma: 0.15
noise: lognormal   # lognormal | uniform
