# Current evaluation set (docs/beyond_paper.md): the 9 evaluation starts at 2.2 m/s steady surge
# speed, each in 8 currents of 0.5 m/s flowing towards 0, 45, ..., 315 deg: 72 scenarios
# (index = 9 * i_current + i_start). Override scenario.speed_mps for another speed.
defaults:
  - paper_eval_schema  # the kind's fields and checks: safeguard_nn.config
  - _self_
name: paper_eval
speed_mps: 2.2
currents:
  - {speed_mps: 0.5, direction_deg: 0.0}
  - {speed_mps: 0.5, direction_deg: 45.0}
  - {speed_mps: 0.5, direction_deg: 90.0}
  - {speed_mps: 0.5, direction_deg: 135.0}
  - {speed_mps: 0.5, direction_deg: 180.0}
  - {speed_mps: 0.5, direction_deg: 225.0}
  - {speed_mps: 0.5, direction_deg: 270.0}
  - {speed_mps: 0.5, direction_deg: 315.0}
