# Evaluation set of Fig. 5: the 9 training starts at 3.5 m/s steady surge speed.
defaults:
  - paper_eval_schema  # the kind's fields and checks: safeguard_nn.config
  - _self_
name: paper_eval
speed_mps: 3.5
