# Adam, full batch, the paper's schedule: lr 0.05 for 30 iterations, then 0.01 for 100.
name: adam
phases:
  - {lr: 0.05, iterations: 30}
  - {lr: 0.01, iterations: 100}
max_iterations: null
grad_clip: null
