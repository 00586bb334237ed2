# sigma(B) = tanh(B / a), eq. (20).
defaults:
  - tanh_schema  # the kind's fields and checks: safeguard_nn.config
  - _self_
kind: tanh
a: 3.0
