# Primary config of train.py. Every key is documented in docs/configuration.md.
defaults:
  - train_schema
  - vehicle: otter
  - scenario: paper_train
  - saturation: neural
  - guidance: default
  - solver: rk4
  - loss: encounter
  - optim: paper
  - logger: tensorboard
  - safeguard: ${vehicle}  # otter: docs/otter_safety.md; unicycle (or safeguard=paper): eq. (14)
  - _self_
  - optional experiment: null

seed: 0
torch_threads: null  # intra-op threads per job (null: torch's default; docs/sweeps.md)
device: cpu  # cpu | cuda | cuda:N | auto: where the closed loop runs (docs/scaling.md)
resume: null

hydra:
  job:
    chdir: false
  callbacks:
    job_return:  # multirun: <job dir>/job_return.json with the returned value (docs/sweeps.md)
      _target_: safeguard_nn.cli.sweep.ReturnRecorder
  job_logging:
    handlers:
      file:  # torchrun: rank N > 0 logs to train_rankN.log beside rank 0's train.log
        filename: ${hydra.runtime.output_dir}/${hydra.job.name}${rank_suffix:}.log
  run:  # torchrun: pass hydra.run.dir=DIR, so that every rank uses the same folder
    dir: outputs/train/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/train/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
