# The paper's literal values (section 4.3): c1 = 1, c2 = 1000, c3 = 100, read as rad/s.
# With the Otter's yaw rates (< 1 rad/s) the turn-rate penalty never activates.
defaults:
  - paper_schema  # the kind's fields and checks: safeguard_nn.config
  - _self_
c1: 1.0
c2: 1000.0
c3: 100.0
turn_rate_unit: rad_s
c_entry: 0.0
kind: paper
