# 6-DOF Otter USV (eq. 23) with the course autopilot; `parameters` overrides OtterParameters.
name: otter
parameters: {}
autopilot:
  omega_n: 3.0
  zeta: 1.0
  munk_gain: 1.0
  kp: null
  ki: null
  kd: null
  u6_max: null
# Default rk4 step [s] (solver=rk4 reads it as sim.step_s).
rk4_step_s: 0.1
