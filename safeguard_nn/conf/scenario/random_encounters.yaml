# Random obstacles, paths (lines, circles, waypoints), starts and speeds; deterministic in `seed`.
# Distribution: docs/encounters.md. current_speed_max > 0 adds random currents (Otter only).
defaults:
  - random_encounters_schema  # the kind's fields and checks: safeguard_nn.config
  - _self_
name: random_encounters
count: 100
seed: 0
current_speed_max: 0.0
