# The Otter safeguard of issue 17 (docs/otter_safety.md; the default before issue 30): the evasion side from the vessel's own course
# (it cannot flip while evasive); sigma = tanh(B/a + atanh(sin e)), i.e. sigma = sin e on the
# true boundary for any weights, which absorbs a course-tracking error up to e there
# (Proposition 1); and a_phi >= T_a * U with T_a derived from the autopilot (null:
# ramp lag / e), so that sigma never turns the course command faster than the autopilot follows.
defaults:
  - otter
  - _self_
starboard_band_deg: 0.0  # the tie band only (as it was trained)
floor: speed
output: logistic
velocity_obstacle: false  # as it was (issue 17; the filter came in issue 31)
