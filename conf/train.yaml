# Primary config of train.py. Every key is documented in docs/configuration.md.
defaults:
  - train_schema
  - vehicle: otter
  - scenario: paper_train
  - saturation: neural
  - guidance: default
  - solver: rk4
  - loss: default
  - optim: paper
  - logger: tensorboard
  - _self_
  - optional experiment: null

seed: 0
resume: null

hydra:
  job:
    chdir: false
  run:
    dir: outputs/train/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/train/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
