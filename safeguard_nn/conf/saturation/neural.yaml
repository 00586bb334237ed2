# sigma_phi(B, y) = tanh(B / a_phi(B, y)), eq. (21); network as in section 4.3.
kind: neural
a_max: 10.0
seed: 0
hidden: [30, 30, 10]
activations: [swish, swish, logcosh]
