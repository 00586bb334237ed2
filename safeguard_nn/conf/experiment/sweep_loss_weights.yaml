# @package _global_
# A local parallel sweep (train.py only) over the loss weights c1 (26) and c2 (27), two jobs at a
# time with joblib (pip install "safeguard-nn[sweep]"):
#   python train.py -m experiment=sweep_loss_weights
# Each job returns its lowest total loss, but the losses of different weights are not comparable:
# rank the jobs by evaluating their best.ckpt with one fixed loss (docs/sweeps.md), or use
# experiment=sweep_loss_weights_optuna, whose trials return their loss under fixed weights.
defaults:
  - override /hydra/launcher: joblib
  - override /loss: paper  # c1 and c2 weigh the paper's loss (25)-(28)

torch_threads: 1  # two 1-thread jobs on a 2-core machine; raise it on a bigger one

hydra:
  launcher:
    n_jobs: 2
  sweeper:
    params:
      loss.c1: 0.5,1.0,2.0
      loss.c2: 0.1,0.3046,1.0
