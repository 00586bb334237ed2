# @package _global_
# Optuna over the loss weights c1 (26) and c2 (27) (pip install "safeguard-nn[sweep]"):
#   python train.py -m experiment=sweep_loss_weights_optuna
# Every trial trains with its own weights, but returns the loss (28) of its best.ckpt under ONE
# fixed set of reference weights (below: those of conf/loss/paper.yaml), on the same scenarios
# and sim settings, so Optuna compares like with like (the callback
# safeguard_nn.cli.sweep.ReferenceObjective; docs/sweeps.md). Keep all but the weights fixed.
# job_return.json of each trial holds that reference loss and the trial's own best loss.
defaults:
  - override /hydra/sweeper: optuna
  - override /hydra/launcher: joblib
  - override /loss: paper  # c1 and c2 weigh the paper's loss (25)-(28)

torch_threads: 1  # two 1-thread jobs on a 2-core machine; raise it on a bigger one

hydra:
  callbacks:
    job_return:
      _target_: safeguard_nn.cli.sweep.ReferenceObjective
      checkpoint: best.ckpt  # the weights each trial delivers (last.ckpt: after its last step)
      loss: {c1: 1.0, c2: 0.3046, c3: 10.0, turn_rate_unit: deg_s, c_entry: 10000.0}
  sweeper:
    direction: minimize
    n_trials: 20
    # Trials per batch: the launcher runs a batch in parallel (joblib here; any launcher works,
    # e.g. hydra/launcher=ray_cluster or slurm), then Optuna asks for the next batch.
    n_jobs: 2
    sampler:
      seed: 0
    params:
      loss.c1: tag(log, interval(0.5, 2.0))
      loss.c2: tag(log, interval(0.1, 1.0))
