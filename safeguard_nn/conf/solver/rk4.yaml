# @package sim
# Fixed-step classical Runge-Kutta (torchdiffeq "rk4").
horizon_s: 90.0
samples: 901
method: rk4
step_s: ${vehicle.rk4_step_s}  # the vehicle's default: otter 0.1 s, unicycle 0.02 s
adjoint: false
compile: true
engine: fused  # fused (rk4 + AOT-compiled stages + discrete adjoint, docs/benchmarks.md) | torchdiffeq
dtype: float64
