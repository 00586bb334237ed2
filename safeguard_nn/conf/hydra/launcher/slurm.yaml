# SLURM through submitit (pip install "safeguard-nn[sweep]"): python train.py -m hydra/launcher=slurm
# Every key below is Hydra's submitit_slurm schema and can be overridden on the command line, e.g.
#   hydra.launcher.partition=cpu hydra.launcher.timeout_min=600 hydra.launcher.account=myproj
# One SLURM array task per sweep job; docs/sweeps.md.
defaults:
  - submitit_slurm
  - _self_

partition: null          # null: the cluster's default partition
account: null
qos: null
timeout_min: 240         # per job [min]; the paper's 130 iterations take far less on 4 cores
nodes: 1
tasks_per_node: 1
cpus_per_task: 4         # torch uses these threads (OMP_NUM_THREADS is set from it below)
gpus_per_node: null      # CPU training; the closed loop is small
mem_gb: 8
array_parallelism: 32    # at most this many jobs of the array run at once
max_num_timeout: 0       # no automatic resubmission (a resubmitted run would start afresh)
setup:                   # shell lines run in the sbatch script before the job
  - export OMP_NUM_THREADS=${hydra.launcher.cpus_per_task}
