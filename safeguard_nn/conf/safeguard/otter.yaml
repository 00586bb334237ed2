# The Otter's safeguard (docs/otter_safety.md, the default since issue 30): the evasion side
# from the vessel's own course; sigma = tanh(B/a + atanh(sin e)), i.e. sigma = sin e on the true
# boundary for any weights (Proposition 1); and a slope floor at the vessel's actual approach
# speed, a >= T_a * max(Bdot, 0) (at least 0.3 m), T_a = ramp lag / e, so that sigma never turns
# the course command faster than the autopilot follows, yet may be steep where the vessel
# passes tangentially or moves away. The network maps its output through an algebraic sigmoid (its
# gradient never vanishes). safeguard=otter_speed is the issue-17 law (floor T_a * U).
defaults:
  - otter_schema  # the kind's fields and checks: safeguard_nn.config
  - _self_
kind: otter
side: course  # course (the vessel's course over ground) | colreg | nominal
tracking_error_deg: 30.0  # the course-error bound e the margin absorbs [deg]
# within 1 deg of head-on the side is starboard (COLREG Rule 14(c)); the course over ground's
# first swing against a yaw moment (~0.01 deg) cannot flip it (issue 33, docs/otter_safety.md)
starboard_band_deg: 1.0
floor: approach  # speed (T_a * U) | approach (T_a * max(Bdot, 0), at least 0.3 m)
a_min_time_s: null  # T_a [s]; null: the autopilot's ramp lag / e
output: algebraic  # algebraic | logistic (the network's output map onto (a_lo, a_max))
# with moving targets (any speed, several at once): kappa's course where the vessel's
# manoeuvre to it clears every target for good, else the nearest course whose manoeuvre does;
# the manoeuvre: straight for turn_delay_s, then a turn at turn_rate_deg_s, on discs enlarged by
# turn_margin_m (docs/moving_obstacles.md; off: the Otter safeguard of issue 30 alone)
velocity_obstacle: true
turn_rate_deg_s: 15.0
turn_delay_s: 0.5
turn_margin_m: 1.0  # added to every target's radius in the filter [m]
