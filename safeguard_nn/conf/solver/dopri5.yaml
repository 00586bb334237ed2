# @package sim
# Adaptive Dormand-Prince 5(4) (torchdiffeq "dopri5").
horizon_s: 90.0
samples: 901
method: dopri5
step_s: null
rtol: 1.0e-6
atol: 1.0e-8
adjoint: false
compile: true
engine: torchdiffeq  # adaptive steps: always torchdiffeq
dtype: float64
