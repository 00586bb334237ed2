# SB-MPC baseline (Johansen, Perez & Cristofaro, IEEE T-ITS 2016): the LOS law without the
# safeguard kappa, plus a course offset and a speed factor chosen every decision period from a
# finite set of control behaviours, each simulated over the horizon on the vehicle's own closed
# loop and scored by collision risk, COLREG (Rules 14-15) and deviation. The saturation and
# safeguard groups are unused. Sources and scaling of every value: docs/sbmpc.md.
#   python evaluate.py guidance=sbmpc scenario=imazu sim.horizon_s=50 sim.samples=501
defaults:
  - sbmpc_schema  # the kind's fields and checks: safeguard_nn.config
  - _self_
# LOS (eqs. 5-9), as guidance=default
lookahead_m: 20.0
mu: 0.5
safety_margin_m: 0.0
side_tolerance: 1.0e-4
# control behaviours: course offsets chi_ca [deg] (positive: starboard) x speed factors P
course_offsets_deg: [-90, -75, -60, -45, -30, -15, 0, 15, 30, 45, 60, 75, 90]
speed_factors: [1.0, 0.5, 0.0]
decision_period_s: 2.0  # a behaviour is chosen every period and held meanwhile [s]
horizon_s: 30.0  # prediction horizon T [s]
prediction_step_s: 0.1  # rk4 step of the prediction (the Otter's own; 0.25 s diverged at 3-4 m/s); the cost samples every step [s]
safe_margin_m: 3.0  # d_safe: the collision risk acts at clearances to a target's disc below it [m]
close_margin_m: 15.0  # d_close: the COLREG penalty applies at clearances below it [m]
exponent_p: 1.0  # R = tau^-p (d_safe / d)^q, d the clearance
exponent_q: 4.0
k_coll: 0.5  # C = k_coll |v - w|^2 [s^2/m^2]
kappa: 3.0  # COLREG penalty
k_p: 2.5  # cost of slowing down: k_p (1 - P)
k_chi: 1.3  # cost of an offset: k_chi chi_ca^2 [1/rad^2]
k_dp: 2.0  # cost of a change of speed factor: k_dp |P - P_last|
k_dchi_starboard: 0.9  # cost of a change to starboard: k_dchi (chi - chi_last)^2 [1/rad^2]
k_dchi_port: 1.2  # ... to port
