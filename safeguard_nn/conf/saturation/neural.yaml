# sigma_phi(B, y) = tanh(B / a_phi(B, y)), eq. (21); network as in section 4.3.
defaults:
  - neural_schema  # the kind's fields and checks: safeguard_nn.config
  - _self_
kind: neural
a_max: 10.0
seed: ${seed}  # weight initialisation seed (default: the run's top-level seed)
hidden: [30, 30, 10]
activations: [swish, swish, logcosh]
