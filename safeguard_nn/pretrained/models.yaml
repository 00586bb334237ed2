# Provenance of the shipped checkpoints (pretrained/README.md); tests/test_pretrained.py checks
# that each stored config equals conf/train.yaml + overrides except exactly stale_keys (keys
# renamed since a model was trained are read under today's names: RENAMED there).
otter.ckpt:  # the default model since issue 30 (retrained in issue 33: the starboard band)
  command: python train.py seed=0 torch_threads=1 logger.progress=false
  selected: last.ckpt
  overrides:
  - seed=0
  - torch_threads=1
  - logger.progress=false
  commit: a818f2f  # issue 33 point 1 (guidance.starboard_band_deg=1 in safeguard=otter)
  seed: 0
  iteration: 130
  wall_s: 244  # the whole command (/usr/bin/time), beside the seed-1 run on the 2-core VM
  stale_keys: []
  added_keys:  # did not exist when it was trained; these values are how it was trained
    safeguard.kind: otter  # issue 29: the safeguard is a typed kind (its keys moved there)
    safeguard.velocity_obstacle: any  # issue 31: did not exist; trained on static scenarios only, where the filter does not act
    safeguard.turn_rate_deg_s: any  # this and the next two act only with the filter on
    safeguard.turn_delay_s: any
    safeguard.turn_margin_m: any
  metrics:
    loss/total: 33707.73073393844  # the whole-encounter objective (loss.kind=encounter)
    loss/paper_total: 123335.79749865824
    objective/cross_track: 23391.762694041576
    objective/turn_rate: 7119.490648892165
    objective/cpa: 2587.8308905775334
    objective/apparent: 608.6465004271633
    loss/entry: 0.0
    safety/min_clearance_m: 1.1113696195167222
    safety/entered: 0.0
otter_speed.ckpt:  # the default model of issue 17 (then otter.ckpt)
  command: python train.py safeguard=otter_speed loss=paper seed=0 torch_threads=1 logger.progress=false
  selected: last.ckpt
  overrides:
  - safeguard=otter_speed
  - loss=paper
  - seed=0
  - torch_threads=1
  - logger.progress=false
  commit: 308fcc11e068342b0048ad4e3e30a09bdfcffa63
  seed: 0
  iteration: 130
  wall_s: 259.2
  stale_keys: []
  added_keys:  # did not exist when it was trained; these values are how it was trained
    safeguard.kind: otter  # issue 29: the safeguard is a typed kind (its keys moved there)
    safeguard.velocity_obstacle: false  # issue 31: the velocity-obstacle filter did not exist (off)
    safeguard.turn_rate_deg_s: any  # this and the next two act only with the filter on
    safeguard.turn_delay_s: any
    safeguard.turn_margin_m: any
    safeguard.starboard_band_deg: 0.0  # issue 33: its side had the tie band only
    loss.kind: paper  # the loss (25)-(28); issue 30 added the whole-encounter objective
    loss.w_xt: any  # this and the next six act only with loss.kind=encounter (issue 30)
    loss.w_turn: any
    loss.w_cpa: any
    loss.d_cpa_m: any
    loss.w_apparent: any
    loss.apparent_deg: any
    loss.apparent_range_m: any
    safeguard.floor: speed  # the floor T_a*U (issue 17); issue 30 added the approach floor
    safeguard.output: logistic  # the clamped logistic output map
    saturation.init_a_m: any  # acts only with safeguard.output=algebraic
    device: cpu  # every shipped model was trained on the CPU (issue 20)
    vehicle.actuators.kind: generalized
    scenario.moving_share: 0.0  # static obstacles (issue 19)
    scenario.moving_speed_mps: [0.3, 1.5]  # acts only with moving_share > 0
    scenario.cases: null  # scenario=imazu only (this and the next four)
    scenario.own_speed_mps: 2.0
    scenario.length_scale: 0.01
    scenario.target_radius_m: 850.0
    scenario.target_course: waypoints
    saturation.inputs: paper  # the paper's 5 inputs
  metrics:
    loss/total: 233062.6445317716
    loss/cross_track: 201839.98305187418
    loss/turn_rate: 31222.66147989739
    loss/entry: 0.0
    loss/penalised_fraction: 0.052304524928331375
    loss/evasive_fraction: 0.09737997502088547
    safety/min_clearance_m: 1.1270556556845825
    safety/entered: 0.0
paper_otter.ckpt:
  command: python train.py safeguard=paper loss=paper seed=0 torch_threads=1 logger.progress=false
  selected: best.ckpt
  overrides:
  - safeguard=paper
  - loss=paper
  - seed=0
  - torch_threads=1
  - logger.progress=false
  commit: 308fcc11e068342b0048ad4e3e30a09bdfcffa63
  seed: 0
  iteration: 70
  wall_s: 256.6
  stale_keys: []
  added_keys:  # did not exist when it was trained; these values are how it was trained
    safeguard.kind: paper  # issue 29: the safeguard is a typed kind (its keys moved there)
    safeguard.velocity_obstacle: false  # issue 31: the velocity-obstacle filter did not exist (off)
    safeguard.discrete_guarantee: false  # issue 33: the unicycle's discrete-time margin, off
    loss.kind: paper  # the loss (25)-(28); issue 30 added the whole-encounter objective
    loss.w_xt: any  # this and the next six act only with loss.kind=encounter (issue 30)
    loss.w_turn: any
    loss.w_cpa: any
    loss.d_cpa_m: any
    loss.w_apparent: any
    loss.apparent_deg: any
    loss.apparent_range_m: any
    saturation.init_a_m: any  # acts only with safeguard.output=algebraic
    device: cpu  # every shipped model was trained on the CPU (issue 20)
    vehicle.actuators.kind: generalized
    scenario.moving_share: 0.0  # static obstacles (issue 19)
    scenario.moving_speed_mps: [0.3, 1.5]  # acts only with moving_share > 0
    scenario.cases: null  # scenario=imazu only (this and the next four)
    scenario.own_speed_mps: 2.0
    scenario.length_scale: 0.01
    scenario.target_radius_m: 850.0
    scenario.target_course: waypoints
    saturation.inputs: paper  # the paper's 5 inputs
  metrics:
    loss/total: 69357.01741192273
    loss/cross_track: 60473.3246610999
    loss/turn_rate: 8541.960245197826
    loss/entry: 341.73250562500397
    loss/penalised_fraction: 0.024362139403820038
    loss/evasive_fraction: 0.07397805154323578
    safety/min_clearance_m: -0.09400506448059431
    safety/entered: 2.0
current_otter.ckpt:
  command: python train.py experiment=current_training safeguard=otter_speed loss=paper 'optim.phases=[{lr:0.01,iterations:40}]' resume=outputs/beyond_paper/fine_tune_start.ckpt logger.progress=false torch_threads=1
  selected: last.ckpt
  fine_tuned_from: otter_speed.ckpt  # (then otter.ckpt) via `currents_and_bends fine-tune-start` (its weights, fresh Adam)
  overrides:  # resume= left out: a launch key, not compared (LAUNCH_KEYS, tests/test_pretrained.py)
  - experiment=current_training
  - safeguard=otter_speed
  - loss=paper
  - optim.phases=[{lr:0.01,iterations:40}]
  - logger.progress=false
  - torch_threads=1
  commit: dc3b2d59bc93ed639a6f15239e0c132945a6c8f7
  seed: 0
  iteration: 40
  wall_s: 243.5
  stale_keys: []
  added_keys:  # did not exist when it was trained; these values are how it was trained
    safeguard.kind: otter  # issue 29: the safeguard is a typed kind (its keys moved there)
    safeguard.velocity_obstacle: false  # issue 31: the velocity-obstacle filter did not exist (off)
    safeguard.turn_rate_deg_s: any  # this and the next two act only with the filter on
    safeguard.turn_delay_s: any
    safeguard.turn_margin_m: any
    safeguard.starboard_band_deg: 0.0  # issue 33: its side had the tie band only
    loss.kind: paper  # the loss (25)-(28); issue 30 added the whole-encounter objective
    loss.w_xt: any  # this and the next six act only with loss.kind=encounter (issue 30)
    loss.w_turn: any
    loss.w_cpa: any
    loss.d_cpa_m: any
    loss.w_apparent: any
    loss.apparent_deg: any
    loss.apparent_range_m: any
    safeguard.floor: speed  # the floor T_a*U (issue 17); issue 30 added the approach floor
    safeguard.output: logistic  # the clamped logistic output map
    saturation.init_a_m: any  # acts only with safeguard.output=algebraic
  metrics:  # the stored metrics: the evaluation of iteration 39 on that iteration's current draw
    loss/total: 238883.6149473411
    loss/cross_track: 206094.04932469167
    loss/turn_rate: 32789.5656226494
    loss/entry: 0.0
    loss/penalised_fraction: 0.05026062950491905
    loss/evasive_fraction: 0.09666666388511658
    safety/min_clearance_m: 0.658675721915241
    safety/entered: 0.0
    scenario/current_mean_speed_mps: 0.2705995935783791
curved_otter.ckpt:
  command: python train.py experiment=curved_training safeguard=otter_speed loss=paper 'optim.phases=[{lr:0.003,iterations:40}]' resume=outputs/beyond_paper/fine_tune_start.ckpt logger.progress=false torch_threads=1
  selected: best.ckpt
  fine_tuned_from: otter_speed.ckpt  # (then otter.ckpt) via `currents_and_bends fine-tune-start` (its weights, fresh Adam)
  overrides:  # resume= left out: a launch key, not compared (LAUNCH_KEYS, tests/test_pretrained.py)
  - experiment=curved_training
  - safeguard=otter_speed
  - loss=paper
  - optim.phases=[{lr:0.003,iterations:40}]
  - logger.progress=false
  - torch_threads=1
  commit: dc3b2d59bc93ed639a6f15239e0c132945a6c8f7
  seed: 0
  iteration: 9
  wall_s: 242.5
  stale_keys: []
  added_keys:  # did not exist when it was trained; these values are how it was trained
    safeguard.kind: otter  # issue 29: the safeguard is a typed kind (its keys moved there)
    safeguard.velocity_obstacle: false  # issue 31: the velocity-obstacle filter did not exist (off)
    safeguard.turn_rate_deg_s: any  # this and the next two act only with the filter on
    safeguard.turn_delay_s: any
    safeguard.turn_margin_m: any
    safeguard.starboard_band_deg: 0.0  # issue 33: its side had the tie band only
    loss.kind: paper  # the loss (25)-(28); issue 30 added the whole-encounter objective
    loss.w_xt: any  # this and the next six act only with loss.kind=encounter (issue 30)
    loss.w_turn: any
    loss.w_cpa: any
    loss.d_cpa_m: any
    loss.w_apparent: any
    loss.apparent_deg: any
    loss.apparent_range_m: any
    safeguard.floor: speed  # the floor T_a*U (issue 17); issue 30 added the approach floor
    safeguard.output: logistic  # the clamped logistic output map
    saturation.init_a_m: any  # acts only with safeguard.output=algebraic
  metrics:
    loss/total: 443689.4183500648
    loss/cross_track: 432382.3877300819
    loss/turn_rate: 11307.030619982863
    loss/entry: 0.0
    loss/penalised_fraction: 0.04470370337367058
    loss/evasive_fraction: 0.15561111271381378
    safety/min_clearance_m: 1.0801320110015222
    safety/entered: 0.0
moving_otter.ckpt:
  command: python train.py experiment=moving_training safeguard=otter_speed loss=paper seed=0 torch_threads=1 logger.progress=false
  selected: last.ckpt
  overrides:
  - experiment=moving_training
  - safeguard=otter_speed
  - loss=paper
  - seed=0
  - torch_threads=1
  - logger.progress=false
  commit: 7225fe0  # the working tree of 09:38, committed as 7225fe0 (issue 19)
  seed: 0
  iteration: 130
  wall_s: 1642.0
  stale_keys: []
  added_keys:  # did not exist when it was trained; these values are how it was trained
    safeguard.kind: otter  # issue 29: the safeguard is a typed kind (its keys moved there)
    safeguard.velocity_obstacle: false  # issue 31: the velocity-obstacle filter did not exist (off)
    safeguard.turn_rate_deg_s: any  # this and the next two act only with the filter on
    safeguard.turn_delay_s: any
    safeguard.turn_margin_m: any
    safeguard.starboard_band_deg: 0.0  # issue 33: its side had the tie band only
    loss.kind: paper  # the loss (25)-(28); issue 30 added the whole-encounter objective
    loss.w_xt: any  # this and the next six act only with loss.kind=encounter (issue 30)
    loss.w_turn: any
    loss.w_cpa: any
    loss.d_cpa_m: any
    loss.w_apparent: any
    loss.apparent_deg: any
    loss.apparent_range_m: any
    safeguard.floor: speed  # the floor T_a*U (issue 17); issue 30 added the approach floor
    safeguard.output: logistic  # the clamped logistic output map
    saturation.init_a_m: any  # acts only with safeguard.output=algebraic
    device: cpu  # every shipped model was trained on the CPU (issue 20)
  metrics:
    loss/total: 1141486.5984877073
    loss/cross_track: 890160.4882793222
    loss/turn_rate: 220387.43604584475
    loss/entry: 30938.67416254047
    loss/fixed_part: 225503.20019325122
    safety/min_clearance_m: -0.39540312263014243
    safety/entered: 2.0
