# The whole-encounter objective (safeguard_nn/scoring/encounter.py, docs/training.md), what
# training minimises by default since issue 30: integral of cross-track^2 and turn rate^2 over
# the whole horizon (the return to the path included), a passing-distance (CPA) margin and a
# readily apparent course change, plus the penetration penalty. It does not depend on the
# nominal set N, so two safeguards compare by it. c1-c3 score the paper's loss beside it.
# c1-c3, turn_rate_unit and c_entry: those of loss=paper (the schema's defaults,
# safeguard_nn.config.schema.LossConfig).
defaults:
  - encounter_schema  # the kind's fields and checks: safeguard_nn.config
  - _self_
kind: encounter
w_xt: 1.0
w_turn: 0.1
w_cpa: 100.0
d_cpa_m: 2.0  # one hull length of the Otter (2.0 m)
w_apparent: 1.0
apparent_deg: 20.0
apparent_range_m: 10.0
