# 6-DOF Otter USV (eq. 23) with the course autopilot; `parameters` overrides OtterParameters.
defaults:
  - otter_schema  # the kind's fields and checks: safeguard_nn.config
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
# How (u1, u6) reach the hull: generalized (the paper's) | propellers (docs/propellers.md).
actuators: generalized
propellers:
  T_n: null  # shaft-speed time constant [s]; null: 0.1
  k_pos: null  # forward thrust coefficient [N s^2/rad^2]; null: 0.01108
  k_neg: null  # reverse thrust coefficient [N s^2/rad^2]; null: 0.006445
  n_max: null  # [rad/s]; null: from the forward bollard pull
  n_min: null  # [rad/s]; null: from the reverse bollard pull
  l1: null  # port propeller's body y [m]; null: -pontoon_y
  l2: null  # starboard propeller's body y [m]; null: +pontoon_y
  allocation: yaw_first  # yaw_first | surge_first | pvs
  thrust_blend_newtons: 1.0  # smooth sqrt below this thrust [N]; 0: exact
# Default rk4 step [s] (solver=rk4 reads it as sim.step_s).
rk4_step_s: 0.1
