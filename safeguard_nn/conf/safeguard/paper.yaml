# @package _global_
# The paper's safeguard, eq. (14): the side from the nominal course, a_phi in (0, a_max), no
# tracking margin. Theorem 2 holds for the unicycle; `safeguard=paper` reproduces Figs. 5-6.
guidance:
  side: nominal
  tracking_error_deg: 0.0
saturation:
  a_min_time_s: 0.0
  floor: speed
  output: logistic
