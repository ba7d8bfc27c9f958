# A Slurm preset for sweeps (README "Run on a cluster"): each job of a sweep one Slurm task through
# hydra-submitit-launcher (pip install 'acopfbench[launchers]'), e.g.
#   acopfbench -m hydra/launcher=slurm hydra.launcher.partition=cpu experiment=paper
# One IPOPT per process and one thread each (the suite's rule, acopfbench/core/threads.py): one CPU
# per task; the dataset cache must be on a file system every node sees (data.cache_dir), and the
# MLflow store a server (tracking.uri=http://host:5000), since sqlite over NFS is not safe.
defaults:
  - submitit_slurm

partition: null          # your cluster's partition (null: its default)
timeout_min: 240         # a 118-bus job with an empty dataset cache takes about 10 minutes here
cpus_per_task: 1
mem_gb: 4                # the 118-bus build peaks near 1.2 GB over 2 processes; 1354 buses near 1 GB each
tasks_per_node: 1
nodes: 1
array_parallelism: 64    # jobs of the sweep running at once
setup:
  - export OMP_NUM_THREADS=1
