# N-1 on the branches: sample k has exactly one branch out of service, drawn uniformly from
# default_rng([data.seed, k, 104729]) among the branches whose outage cuts no bus off (no bridge);
# each sample is labelled and certified on its own network, the samples table says which branch
# (br_out).  Only methods that take the topology, or need none (flat, default, random, oracle,
# oracle_label), run on it (acopfbench/data/topology.py).
#   acopfbench method=flat data/topology=n-1 case=22
name: n-1
