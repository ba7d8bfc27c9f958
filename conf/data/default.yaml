defaults:
  - sampler: uniform_per_bus   # the load sampler: uniform_per_bus | glocal | per_load_uniform | profile (conf/data/sampler/)
  - topology: fixed            # fixed | n-1 (one branch out per sample) | n-1-gen (one generator out) (conf/data/topology/)
  - _self_

test_sampler: null     # null: the test loads are the dataset's split; a sampler (its mapping, or
                       # +data/sampler@data.test_sampler=glocal): the test loads' own dataset (out of distribution)
n_samples: null        # null: case_defaults (4000 for 22-bus, 1900 for 118-bus, 2000 for 39-bus)
random_starts: null    # null: each sample labelled by continuation of the nominal optima (the paper's sampler);
                       # k: from every start (nominal optima, flat, k random); the wide samplers' null is 0 (measured)
seed: 0
test_frac: 0.1
local_choice: worst    # which strictly local solution labels a local sample: worst | random
local_shortfall: null  # too few local solutions for local_frac: shrink (exact share, smaller training set) |
                       # keep (all of them local, the achieved share logged); null: shrink for uniform_per_bus, else keep
keep_infeasible: false # true: the infeasible / failed samples reach the method apart (ts.unlabelled_train/test)
lagrangian_variants: [faithful]   # targets stored per variant; a run adds its method's variant
lagrangian_solve: null  # null: case_defaults (continuation for 118-bus, else flat): how the Lagrangian targets are minimised
certificate: soc       # rigorous lower bound per sample: soc | sdp (chordal SDP) | false; true = legacy IPOPT SOC (not rigorous)
shard_size: 100
cache_dir: null        # null: runs/datasets
