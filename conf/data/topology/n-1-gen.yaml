# N-1 on the generators: sample k has exactly one generator out of service, drawn uniformly
# among those whose outage leaves a generator at every reference bus that had one and in every
# island with load, and total Pmax >= the total nominal load (gen_out in the samples table).
#   acopfbench method=flat data/topology=n-1-gen case=22
name: n-1-gen
