# The Imazu benchmark's 22 encounters (packaged; safeguard_nn/scenarios/imazu.py),
# scaled to the vehicle: distances x length_scale, speeds x own_speed_mps / own ship's speed
# (targets by the same factor), times x length_scale / that factor. Targets are discs of
# target_radius_m x length_scale (850 m -> 8.5 m) moving at constant velocity along their
# first waypoint leg (target_course=course: along course_deg).
#   python evaluate.py scenario=imazu sim.horizon_s=50 sim.samples=501
#   python evaluate.py scenario=imazu 'scenario.cases=[imazu01,imazu05]' vehicle=unicycle
# Horizon: one for the whole set, sim.horizon_s (solver group), as for every scenario. Each
# case's scaled t_end_s is t_end_s x time_scale: with these defaults imazu01 35 s, the other
# 21 cases 50 s, so sim.horizon_s=50 covers the largest scaled t_end_s of any selection.
defaults:
  - imazu_schema  # the kind's fields and checks: safeguard_nn.config
  - _self_
name: imazu
path: null  # null: the packaged cases (benchmarks/imazu.json); a file in that schema, relative to the working directory
cases: null  # list of case names (e.g. [imazu01, imazu12]); null: all, in file order
own_speed_mps: 2.0  # the own ship's speed on the vehicle [m/s] (Otter: 0.2 .. 4.8)
length_scale: 0.01  # model metres per full-scale metre [-]
target_radius_m: 850.0  # each target's safety radius at full scale [m] (x length_scale)
target_course: waypoints  # targets sail their first waypoint leg (the source's motion) | course
