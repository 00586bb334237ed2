# Unicycle kinematics (eq. 1): constant speed over ground, the course is the input.
defaults:
  - unicycle_schema  # the kind's fields and checks: safeguard_nn.config
  - _self_
name: unicycle
# Default rk4 step [s] (solver=rk4 reads it as sim.step_s): at 0.02 s the rk4 error of a vehicle
# sliding along a boundary is ~4e-7 m, below the 1e-6 m entry tolerance (0.1 s: ~3e-4 m).
rk4_step_s: 0.02
