# LOS guidance (eqs. 5-9): lookahead Delta [m], gain mu [1/s]; guidance-only obstacle margin [m].
lookahead_m: 20.0
mu: 0.5
safety_margin_m: 0.0
# Tie band of the evasion side in kappa (eq. 14): side +S(z_o) while kappa_bar^T S z_o >= -tol.
# 0 = the paper's sgn; 1e-4 makes exactly head-on starts immune to rounding (docs/decisions.md).
side_tolerance: 1.0e-4
