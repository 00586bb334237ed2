# 6-DOF Otter USV (eq. 23) with the course autopilot; `parameters` overrides OtterParameters.
name: otter
parameters: {}
autopilot:
  kp: null
  ki: null
  kd: null
  u6_max: null
