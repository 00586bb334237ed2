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
# vehicle=unicycle: the safeguard on discs enlarged by the step's margin, so that no rk4 step
# enters a true disc for any weights (docs/safety.md, issue 33); static obstacles only.
discrete_guarantee: false
