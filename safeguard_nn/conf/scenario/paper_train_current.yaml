# The paper's training set (81 scenarios) in one constant current: 0.5 m/s flowing East (a cross
# current for the northbound paths). Beyond the paper: docs/beyond_paper.md.
defaults:
  - paper_train_schema  # the kind's fields and checks: safeguard_nn.config
  - _self_
name: paper_train
currents:
  - {speed_mps: 0.5, direction_deg: 90.0}
