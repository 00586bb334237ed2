# LOS guidance (eqs. 5-9): lookahead Delta [m], gain mu [1/s]; guidance-only obstacle margin [m].
lookahead_m: 20.0
mu: 0.5
safety_margin_m: 0.0
