# Adam, full batch, the paper's schedule: lr 0.05 for 30 iterations, then 0.01 for 100.
# grad_clip (beyond the paper) caps the gradient norm at 1e5 (typical norms are 1e4..1e5): one
# iteration that cuts into the obstacle gives a gradient ~300x larger, and Adam's moments then
# carried the network into a flat region (a_phi = a_max everywhere) that it never left.
name: adam
phases:
  - {lr: 0.05, iterations: 30}
  - {lr: 0.01, iterations: 100}
max_iterations: null
grad_clip: 1.0e5
