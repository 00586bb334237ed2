"""Curved-route training set (``scenario=curved_train``): obstacles sitting on path bends.

Beyond the paper (issue 8, point 4). The paper trains on straight paths only; this set puts the
obstacle *on* a curved part of the path. Four geometries, all starting at the origin going North
(θ = 0 at the origin), each with the obstacle centre on the path:

- ``circle cw``: clockwise circle (starboard turn) of radius :data:`CIRCLE_RADIUS_M`, obstacle
  centre at arc length :data:`OBSTACLE_ARC_M` along the circle;
- ``circle ccw``: the mirror image (port turn);
- ``bend right`` / ``bend left``: waypoints (0, 0) → (:data:`OBSTACLE_ARC_M`, 0) → a second leg
  turned by ±:data:`BEND_DEG`, obstacle centre on the middle waypoint, where the biarc path has
  non-zero curvature on both sides.

× the surge forces :data:`CURVED_SURGE_FORCES_N` × the start offsets :data:`START_OFFSETS_M`
along the path normal at θ = 0 (positive: to starboard), heading along the path: 4 × 5 × 3 = 60
scenarios, index = 15·geometry + 3·force + offset. The circle radius keeps the fastest scenario
(300 N, 4.05 m/s, 365 m in 90 s) from meeting the obstacle a second time.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from torch import Tensor

from safeguard_nn.geometry import paths
from safeguard_nn.geometry.paths import Path
from safeguard_nn.scenarios.sets import PAPER_OBSTACLE, ScenarioSet

__all__ = [
    "BEND_DEG",
    "CIRCLE_RADIUS_M",
    "CURVED_SURGE_FORCES_N",
    "OBSTACLE_ARC_M",
    "START_OFFSETS_M",
    "curved_geometries",
    "curved_training_set",
]

#: Surge forces [N]: 100 … 300 N in 50 N steps.
CURVED_SURGE_FORCES_N = (100.0, 150.0, 200.0, 250.0, 300.0)
#: Start offsets along the path normal at θ = 0 [m] (positive: starboard).
START_OFFSETS_M = (-4.0, 0.0, 4.0)
#: Radius of the training circles [m].
CIRCLE_RADIUS_M = 60.0
#: Arc length from θ = 0 to the obstacle on the circles, and the first leg of the bends [m].
OBSTACLE_ARC_M = 30.0
#: Turning angle of the waypoint bends [°].
BEND_DEG = 60.0
#: Obstacle radius [m] (the paper's).
OBSTACLE_RADIUS_M = PAPER_OBSTACLE[2]


def _circle(clockwise: bool) -> tuple[Path, tuple[float, float]]:
    r = CIRCLE_RADIUS_M
    beta = -math.pi / 2 if clockwise else math.pi / 2  # bearing centre → origin (path goes North)
    centre = [-r * math.cos(beta), -r * math.sin(beta)]
    path = paths.circle(centre, r, clockwise, start_angle=beta)
    p, _ = path.evaluate(torch.tensor([OBSTACLE_ARC_M], dtype=torch.float64))
    return path, (float(p[0, 0]), float(p[0, 1]))


def _bend(sign: float) -> tuple[Path, tuple[float, float]]:
    leg, turn = OBSTACLE_ARC_M, math.radians(BEND_DEG) * sign
    corner = (leg, 0.0)
    end = (leg + 2 * leg * math.cos(turn), 2 * leg * math.sin(turn))
    return paths.waypoints([[0.0, 0.0], list(corner), list(end)]), corner


def curved_geometries() -> list[tuple[str, Path, tuple[float, float]]]:
    """(name, one-path batch, obstacle centre NED [m]) of the four geometries, in set order."""
    return [
        ("circle cw", *_circle(True)),
        ("circle ccw", *_circle(False)),
        ("bend right", *_bend(1.0)),
        ("bend left", *_bend(-1.0)),
    ]


def curved_training_set(steady_speed: Callable[[Tensor], Tensor]) -> ScenarioSet:
    """The 60-scenario curved training set (see the module docstring).

    Args:
        steady_speed: surge forces [N] → the Otter's steady surge speeds [m/s].
    """
    f64 = torch.float64
    forces = torch.tensor(CURVED_SURGE_FORCES_N, dtype=f64)
    speeds = steady_speed(forces).to(f64)
    path_list, starts, headings, obstacles, force, speed, labels = [], [], [], [], [], [], []
    for name, path, (on, oe) in curved_geometries():
        p0, t0 = path.evaluate(torch.zeros(1, dtype=f64))
        normal = torch.stack((-t0[0, 1], t0[0, 0]))
        psi0 = math.atan2(float(t0[0, 1]), float(t0[0, 0]))
        for i, f in enumerate(CURVED_SURGE_FORCES_N):
            for off in START_OFFSETS_M:
                path_list.append(path)
                starts.append(p0[0] + off * normal)
                headings.append(psi0)
                obstacles.append([[on, oe, OBSTACLE_RADIUS_M]])
                force.append(f)
                speed.append(float(speeds[i]))
                labels.append(f"{name} u1={f:.0f} N off={off:+.0f} m")
    s = len(labels)
    start = torch.stack(starts)
    path = paths.concat(path_list)
    return ScenarioSet(
        name="curved_train",
        start=start,
        heading=torch.tensor(headings, dtype=f64),
        path=path,
        theta0=path.project(start),
        obstacles=torch.tensor(obstacles, dtype=f64),
        surge_force=torch.tensor(force, dtype=f64),
        speed=torch.tensor(speed, dtype=f64),
        current=torch.zeros(s, 2, dtype=f64),
        labels=tuple(labels),
    )
