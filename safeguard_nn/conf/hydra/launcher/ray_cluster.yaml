# Ray (pip install "safeguard-nn[sweep]"): python train.py -m hydra/launcher=ray_cluster
# Runs each sweep job as a Ray task on a running Ray cluster (`ray start --head` on one node,
# `ray start --address=<head>:6379` on the others; docs/sweeps.md). It extends the plugin's own
# `hydra/launcher=ray` (which starts a private local Ray when ray.init.address is null), with:
defaults:
  - ray
  - _self_

ray:
  init:  # keyword arguments of ray.init
    # auto: the cluster started on this machine (or $RAY_ADDRESS); or <host>:<port> of the head
    address: auto
    # The plugin (1.2.2) passes 75 MB unless the key is set, which Ray refuses when it connects
    # to a running cluster (hydra issue #2893): null leaves it to the cluster.
    object_store_memory: null
    runtime_env:
      # The workers start where `ray start` ran; this hook moves them into the driver's working
      # directory, so relative paths (multirun/..., checkpoint=..., scenario.path) mean the same
      # as with the other launchers (the directory must exist on every node: shared file system).
      env_vars:
        SAFEGUARD_NN_RAY_CWD: ${hydra.runtime.cwd}
      worker_process_setup_hook: safeguard_nn.cli.sweep.ray_worker_setup
  remote:  # keyword arguments of ray.remote for every job
    num_cpus: 1     # cores per job; Ray sets the worker's OMP_NUM_THREADS to it, torch follows
    max_retries: 0  # no automatic rerun of a job whose worker died (it would start afresh)
