# The unicycle's default: the paper's safeguard (Theorem 2 holds for any weights), applied to
# the discs enlarged by the rk4 step's margin m = 4hU + a_bound*atanh(3hU/r), so that no rk4
# step enters a true disc either, for any weights (issue 33, docs/safety.md). The margin acts
# where its proof holds (rk4 with a fixed step, static discs); elsewhere the continuous-time
# law runs on the true discs. safeguard=paper is the paper's law as published (no margin).
defaults:
  - paper
  - _self_
discrete_guarantee: true
