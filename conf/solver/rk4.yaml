# Fixed-step classical Runge-Kutta (torchdiffeq "rk4").
horizon_s: 60.0
samples: 601
method: rk4
step_s: 0.05
adjoint: false
dtype: float64
