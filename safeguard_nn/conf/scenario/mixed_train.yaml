# The training mix (docs/training.md): the paper's 81 scenarios plus `count` random encounters
# (lines, circles, waypoint paths; 1..max_obstacles obstacles at least min_gap_m from the start;
# starts off the path and off its direction; currents up to current_speed_max), redrawn every
# iteration k with the seed 1,000,000 + 10,000 * seed + k (a resumed run draws the same).
defaults:
  - mixed_train_schema  # the kind's fields and checks: safeguard_nn.config
  - _self_
name: mixed_train
count: 64
seed: ${seed}  # seed of the draw schedule (default: the run's top-level seed)
current_speed_max: 0.5
max_obstacles: 3
min_gap_m: 10.0
