# Primary config of evaluate.py. Every key is documented in docs/configuration.md.
defaults:
  - evaluate_schema
  - vehicle: otter
  - scenario: paper_eval_3_5
  - saturation: neural
  - guidance: default
  - solver: rk4
  - loss: encounter
  - logger: tensorboard
  - safeguard: ${vehicle}  # otter: docs/otter_safety.md; unicycle (or safeguard=paper): eq. (14)
  - _self_
  - optional experiment: null

seed: 0
torch_threads: null  # intra-op threads per job (null: torch's default; docs/sweeps.md)
device: cpu  # cpu | cuda | cuda:N | auto: where the closed loop runs (docs/scaling.md)
checkpoint: pretrained/otter.ckpt  # the default Otter model; the paper's: pretrained/paper_otter.ckpt safeguard=paper
animate: false

hydra:
  job:
    chdir: false
  callbacks:
    job_return:  # multirun: <job dir>/job_return.json with the returned value (docs/sweeps.md)
      _target_: safeguard_nn.cli.sweep.ReturnRecorder
  run:
    dir: outputs/evaluate/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/evaluate/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
