# IPOPT options on top of acopfbench.opf.acopf.ACOPF_IPOPT_OPTIONS (tol 1e-8, constr_viol_tol 1e-6,
# max_iter 1000, mumps); the same set for every method's final solve and the paired baselines.
# baselines: any of flat, default (IPOPT's own start: bounds' midpoints), random; with both flat
# and default the metrics add speedup_vs_best_* against the faster of the two (best_baseline).
ipopt: {}
baselines: [flat, random]
