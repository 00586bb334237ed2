# @package _global_
# Training on moving encounters (docs/moving_obstacles.md): the paper's 81 scenarios plus 64
# random encounters redrawn every iteration (scenario=mixed_train), 70 % of their obstacles
# moving at U(0.3, 1.5) m/s towards a random direction, each drawn to meet the vehicle; the
# network sees the critical obstacle's relative velocity (saturation.inputs=moving, 7 inputs).
#   python train.py experiment=moving_training
# The shipped pretrained/moving_otter.ckpt is this run's last.ckpt (pretrained/README.md).
defaults:
  - override /scenario: mixed_train
scenario:
  moving_share: 0.7
  moving_speed_mps: [0.3, 1.5]
saturation:
  inputs: moving
