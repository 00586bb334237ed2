# Bend evaluation set (docs/beyond_paper.md): obstacles centred ON curved parts of the path.
#   python evaluate.py scenario=bend          (= scenario=file scenario.path=conf/encounters/bend.yaml)
# 5 geometries x 2 speeds (2.2, 3.5 m/s) x 3 starts (on the path, 3 m to port, 3 m to starboard)
# = 30 encounters; every path starts at the origin going North. Circle obstacle centres are on the
# circle to 1 mm (coordinates rounded); bend obstacles sit exactly on a waypoint, where the biarc
# path has non-zero curvature on both sides. Geometries differ from the training set
# (scenario=curved_train: circles R = 60 m, 60 deg bends, obstacle radius 8.5 m).
encounters:
  # clockwise circle R = 40 m, obstacle 35 m along the arc
  - {start: [0.0, 0.0], speed: 2.2, path: {type: circle, center: [0.0, 40.0], radius: 40.0, clockwise: true},
     obstacles: [{center: [30.702, 14.36], radius: 6.0}]}
  - {start: [0.0, -3.0], speed: 2.2, path: {type: circle, center: [0.0, 40.0], radius: 40.0, clockwise: true},
     obstacles: [{center: [30.702, 14.36], radius: 6.0}]}
  - {start: [0.0, 3.0], speed: 2.2, path: {type: circle, center: [0.0, 40.0], radius: 40.0, clockwise: true},
     obstacles: [{center: [30.702, 14.36], radius: 6.0}]}
  - {start: [0.0, 0.0], speed: 3.5, path: {type: circle, center: [0.0, 40.0], radius: 40.0, clockwise: true},
     obstacles: [{center: [30.702, 14.36], radius: 6.0}]}
  - {start: [0.0, -3.0], speed: 3.5, path: {type: circle, center: [0.0, 40.0], radius: 40.0, clockwise: true},
     obstacles: [{center: [30.702, 14.36], radius: 6.0}]}
  - {start: [0.0, 3.0], speed: 3.5, path: {type: circle, center: [0.0, 40.0], radius: 40.0, clockwise: true},
     obstacles: [{center: [30.702, 14.36], radius: 6.0}]}
  # counter-clockwise circle R = 80 m, obstacle 40 m along the arc
  - {start: [0.0, 0.0], speed: 2.2, path: {type: circle, center: [0.0, -80.0], radius: 80.0, clockwise: false},
     obstacles: [{center: [38.354, -9.793], radius: 8.5}]}
  - {start: [0.0, -3.0], speed: 2.2, path: {type: circle, center: [0.0, -80.0], radius: 80.0, clockwise: false},
     obstacles: [{center: [38.354, -9.793], radius: 8.5}]}
  - {start: [0.0, 3.0], speed: 2.2, path: {type: circle, center: [0.0, -80.0], radius: 80.0, clockwise: false},
     obstacles: [{center: [38.354, -9.793], radius: 8.5}]}
  - {start: [0.0, 0.0], speed: 3.5, path: {type: circle, center: [0.0, -80.0], radius: 80.0, clockwise: false},
     obstacles: [{center: [38.354, -9.793], radius: 8.5}]}
  - {start: [0.0, -3.0], speed: 3.5, path: {type: circle, center: [0.0, -80.0], radius: 80.0, clockwise: false},
     obstacles: [{center: [38.354, -9.793], radius: 8.5}]}
  - {start: [0.0, 3.0], speed: 3.5, path: {type: circle, center: [0.0, -80.0], radius: 80.0, clockwise: false},
     obstacles: [{center: [38.354, -9.793], radius: 8.5}]}
  # 45 deg starboard bend, obstacle on the corner waypoint
  - {start: [0.0, 0.0], speed: 2.2, path: {type: waypoints, points: [[0.0, 0.0], [35.0, 0.0], [63.284, 28.284]]},
     obstacles: [{center: [35.0, 0.0], radius: 7.0}]}
  - {start: [0.0, -3.0], speed: 2.2, path: {type: waypoints, points: [[0.0, 0.0], [35.0, 0.0], [63.284, 28.284]]},
     obstacles: [{center: [35.0, 0.0], radius: 7.0}]}
  - {start: [0.0, 3.0], speed: 2.2, path: {type: waypoints, points: [[0.0, 0.0], [35.0, 0.0], [63.284, 28.284]]},
     obstacles: [{center: [35.0, 0.0], radius: 7.0}]}
  - {start: [0.0, 0.0], speed: 3.5, path: {type: waypoints, points: [[0.0, 0.0], [35.0, 0.0], [63.284, 28.284]]},
     obstacles: [{center: [35.0, 0.0], radius: 7.0}]}
  - {start: [0.0, -3.0], speed: 3.5, path: {type: waypoints, points: [[0.0, 0.0], [35.0, 0.0], [63.284, 28.284]]},
     obstacles: [{center: [35.0, 0.0], radius: 7.0}]}
  - {start: [0.0, 3.0], speed: 3.5, path: {type: waypoints, points: [[0.0, 0.0], [35.0, 0.0], [63.284, 28.284]]},
     obstacles: [{center: [35.0, 0.0], radius: 7.0}]}
  # 90 deg port bend, obstacle on the corner waypoint
  - {start: [0.0, 0.0], speed: 2.2, path: {type: waypoints, points: [[0.0, 0.0], [30.0, 0.0], [30.0, -40.0]]},
     obstacles: [{center: [30.0, 0.0], radius: 6.0}]}
  - {start: [0.0, -3.0], speed: 2.2, path: {type: waypoints, points: [[0.0, 0.0], [30.0, 0.0], [30.0, -40.0]]},
     obstacles: [{center: [30.0, 0.0], radius: 6.0}]}
  - {start: [0.0, 3.0], speed: 2.2, path: {type: waypoints, points: [[0.0, 0.0], [30.0, 0.0], [30.0, -40.0]]},
     obstacles: [{center: [30.0, 0.0], radius: 6.0}]}
  - {start: [0.0, 0.0], speed: 3.5, path: {type: waypoints, points: [[0.0, 0.0], [30.0, 0.0], [30.0, -40.0]]},
     obstacles: [{center: [30.0, 0.0], radius: 6.0}]}
  - {start: [0.0, -3.0], speed: 3.5, path: {type: waypoints, points: [[0.0, 0.0], [30.0, 0.0], [30.0, -40.0]]},
     obstacles: [{center: [30.0, 0.0], radius: 6.0}]}
  - {start: [0.0, 3.0], speed: 3.5, path: {type: waypoints, points: [[0.0, 0.0], [30.0, 0.0], [30.0, -40.0]]},
     obstacles: [{center: [30.0, 0.0], radius: 6.0}]}
  # S-bend (starboard, then port), obstacle on the second bend
  - {start: [0.0, 0.0], speed: 2.2, path: {type: waypoints, points: [[0.0, 0.0], [25.0, 0.0], [50.0, 20.0], [90.0, 20.0]]},
     obstacles: [{center: [50.0, 20.0], radius: 5.0}]}
  - {start: [0.0, -3.0], speed: 2.2, path: {type: waypoints, points: [[0.0, 0.0], [25.0, 0.0], [50.0, 20.0], [90.0, 20.0]]},
     obstacles: [{center: [50.0, 20.0], radius: 5.0}]}
  - {start: [0.0, 3.0], speed: 2.2, path: {type: waypoints, points: [[0.0, 0.0], [25.0, 0.0], [50.0, 20.0], [90.0, 20.0]]},
     obstacles: [{center: [50.0, 20.0], radius: 5.0}]}
  - {start: [0.0, 0.0], speed: 3.5, path: {type: waypoints, points: [[0.0, 0.0], [25.0, 0.0], [50.0, 20.0], [90.0, 20.0]]},
     obstacles: [{center: [50.0, 20.0], radius: 5.0}]}
  - {start: [0.0, -3.0], speed: 3.5, path: {type: waypoints, points: [[0.0, 0.0], [25.0, 0.0], [50.0, 20.0], [90.0, 20.0]]},
     obstacles: [{center: [50.0, 20.0], radius: 5.0}]}
  - {start: [0.0, 3.0], speed: 3.5, path: {type: waypoints, points: [[0.0, 0.0], [25.0, 0.0], [50.0, 20.0], [90.0, 20.0]]},
     obstacles: [{center: [50.0, 20.0], radius: 5.0}]}
