# Evaluation set of Fig. 6: the 9 training starts at 2.2 m/s steady surge speed.
defaults:
  - paper_eval_schema  # the kind's fields and checks: safeguard_nn.config
  - _self_
name: paper_eval
speed_mps: 2.2
