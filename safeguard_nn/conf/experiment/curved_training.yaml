# @package _global_
# Training on curved routes (docs/beyond_paper.md): circles and waypoint bends with the obstacle
# on the bend (scenario=curved_train, 60 scenarios).
#   python train.py experiment=curved_training
defaults:
  - override /scenario: curved_train
