# OPFData's sampler: each bus load times its own factor U[l, u] (about +-20 %); Q by the same
# factor (q: same, the power factor kept) or by its own draw from the same range (q: own).
name: per_load_uniform
l: 0.8
u: 1.2
q: same   # same | own
