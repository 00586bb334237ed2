# The paper's loss (25)-(28) as the package uses it (docs/training.md; the
# default before issue 30): the paper's c1 = 1 and c2 = 1000 per (rad/s)^2, with omega compared in deg/s against c3 = 10 deg/s. c2 = 1000 * (pi/180)^2 = 0.3046 per (deg/s)^2 is the
# paper's weight converted to deg/s. With c3 = 10 deg/s the penalty is active on about a third of
# the evasive samples of the paper's training set (the Otter turns at up to ~30 deg/s there);
# the paper's literal c3 = 100 (rad/s or deg/s) never activates: see loss=paper_literal.
defaults:
  - paper_schema  # the kind's fields and checks: safeguard_nn.config
  - _self_
c1: 1.0
c2: 0.3046
c3: 10.0
turn_rate_unit: deg_s
kind: paper
# Beyond the paper: penalty on the squared depth inside an obstacle (0 = the paper's loss).
c_entry: 10000.0
