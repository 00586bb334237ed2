# Default loss: c1 = 1 /m^2, turn-rate penalty c2 (|omega| - c3)^2 with omega in deg/s.
# (placeholder values, tuned in docs/training.md)
c1: 1.0
c2: 1.0
c3: 10.0
turn_rate_unit: deg_s
