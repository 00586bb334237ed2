# tau = (u1, 0, 0, 0, 0, u6) applied directly: the paper's generalised forces, no actuator state.
defaults:
  - generalized_schema  # the kind's fields and checks: safeguard_nn.config
  - _self_
kind: generalized
