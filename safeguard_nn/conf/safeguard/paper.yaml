# The paper's safeguard, eq. (14): the side from the nominal course, a_phi in (0, a_max), no
# tracking margin. Theorem 2 holds for the unicycle; `safeguard=paper` reproduces Figs. 5-6.
defaults:
  - paper_schema  # the kind's fields and checks: safeguard_nn.config
  - _self_
kind: paper
side: nominal  # nominal (sgn of kappa_bar^T S z_o) | colreg (moving obstacles, Rules 13-15)
# vehicle=unicycle: the safeguard on discs enlarged by the rk4 step's margin, so that no rk4 step
# enters a true disc for any weights (docs/safety.md, issue 33); on in safeguard=unicycle (the
# unicycle's default), off here: the paper's law as published.
discrete_guarantee: false
