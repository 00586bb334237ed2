# 6-DOF Otter USV (eq. 23) with the course autopilot; `parameters` overrides OtterParameters.
defaults:
  - otter_schema  # the kind's fields and checks: safeguard_nn.config
  # How (u1, u6) reach the hull: generalized (the paper's) | propellers (docs/propellers.md);
  # choose with vehicle/actuators=propellers
  - actuators: generalized
  - _self_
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
