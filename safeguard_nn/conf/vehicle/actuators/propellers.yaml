# The Otter's two propellers (docs/propellers.md): allocation, shaft dynamics, thrust limits.
# Defaults = Fossen's otter.py.
defaults:
  - propellers_schema  # the kind's fields and checks: safeguard_nn.config
  - _self_
kind: propellers
T_n: null  # shaft-speed time constant [s]; null: 0.1
k_pos: null  # forward thrust coefficient [N s^2/rad^2]; null: 0.01108
k_neg: null  # reverse thrust coefficient [N s^2/rad^2]; null: 0.006445
n_max: null  # [rad/s]; null: from the forward bollard pull
n_min: null  # [rad/s]; null: from the reverse bollard pull
l1: null  # port propeller's body y [m]; null: -pontoon_y
l2: null  # starboard propeller's body y [m]; null: +pontoon_y
allocation: yaw_first  # yaw_first | surge_first | pvs
thrust_blend_newtons: 1.0  # smooth sqrt below this thrust [N]; 0: exact
