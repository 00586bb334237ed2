# Example encounter file: python evaluate.py scenario=file scenario.path=conf/encounters/example.yaml
# Schema: docs/encounters.md. Positions are NED (north, east) in m; angles in degrees (keys *_deg).
obstacles: [{center: [20.0, 0.0], radius: 8.5}]     # default for every encounter

encounters:
  # The paper's head-on geometry, slightly off the centre line, at 200 N surge force (Otter).
  - start: [1.0, -2.0]
    surge_force: 200.0
    path: {type: line, origin: [1.0, -2.0], heading_deg: 0.0}

  # Same at a given steady speed, starting 30 deg off the path direction.
  - start: [1.0, 2.0]
    heading_deg: -30.0
    speed: 3.5
    path: {type: line, origin: [1.0, 2.0], heading_deg: 0.0}

  # A clockwise circle (starboard turn) of radius 40 m through an obstacle of its own.
  - start: [0.0, 0.0]
    speed: 2.2
    path: {type: circle, center: [0.0, 40.0], radius: 40.0, clockwise: true}
    obstacles:
      - {center: [28.3, 11.7], radius: 6.0}

  # A waypoint path (biarcs through every point) with two obstacles and a current to the East.
  - start: [0.0, 0.0]
    speed: 3.0
    path:
      type: waypoints
      points: [[0.0, 0.0], [40.0, 0.0], [70.0, 30.0], [110.0, 30.0]]
    obstacles:
      - {center: [35.0, 1.0], radius: 5.0}
      - {center: [95.0, 31.0], radius: 4.0}
    current: {speed: 0.3, direction_deg: 90.0}
