# @package _global_
# Training under ocean currents (docs/beyond_paper.md): the paper's 81 scenarios, each with a new
# random current every iteration, speed U(0, 0.5) m/s towards U(-180, 180) deg.
#   python train.py experiment=current_training
scenario:
  randomise_current: {max_speed_mps: 0.5, seed: 0}
