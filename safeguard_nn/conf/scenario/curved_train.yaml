# Curved training set (docs/beyond_paper.md, safeguard_nn.scenarios.curved): circles and waypoint bends with
# the obstacle centre on the bend; 4 geometries x 5 surge forces x 3 start offsets = 60 scenarios.
defaults:
  - curved_train_schema  # the kind's fields and checks: safeguard_nn.config
  - _self_
name: curved_train
