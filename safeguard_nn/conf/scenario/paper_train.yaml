# The paper's training set (Fig. 3): 9 starts x 9 surge forces (100..300 N) = 81 scenarios.
defaults:
  - paper_train_schema  # the kind's fields and checks: safeguard_nn.config
  - _self_
name: paper_train
