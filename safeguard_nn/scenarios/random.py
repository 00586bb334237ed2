"""Random encounters (``scenario=random_encounters scenario.count=N scenario.seed=K``).

Every draw comes from one ``torch.Generator`` seeded with ``seed``, so a set is a pure function
of (count, seed, current_speed_max). The distribution (also in ``docs/encounters.md``), per
encounter, with U(a, b) uniform:

- **path**: line, circle or waypoints with probability 1/3 each, starting (θ = 0) at the origin
  in direction ψ ~ U(−180°, 180°). Circle: radius U(30, 80) m, clockwise with probability 1/2.
  Waypoints: 3–5 points (equally likely), legs U(30, 60) m long, each turning U(−60°, 60°) from
  the previous one.
- **obstacles**: 1 … ``max_obstacles`` (default 2; equally likely), radius U(3, 10) m, centred
  at p_r(θ_o) plus a normal offset U(−0.5, 0.5)·r, with θ_o ~ U(25, 50) m for the first and
  θ_o + U(35, 60) m for each next one, i.e. on or next to the path ahead of the start.
- **start**: p_r(0) plus a normal offset U(−5, 5) m; heading = path direction at θ = 0 plus
  U(−45°, 45°).
- **speed**: U(1.4, 4.0) m/s (the Otter's steady speeds of the paper's 100–300 N); the Otter's
  surge force is the one with that steady speed.
- **current** (Otter only, if ``current_speed_max > 0``): speed U(0, current_speed_max) m/s
  flowing towards U(−180°, 180°).

- **moving obstacles** (``moving_share`` > 0): each obstacle moves with probability
  ``moving_share``, at a speed U(``moving_speed_mps``) towards U(−180°, 180°). Its disc above
  is where it *meets* the vehicle: the centre at t = 0 is that point minus t_m·w, with
  t_m = θ_o / speed the time the vehicle needs to reach θ_o, so the encounter happens (head-on,
  crossing or overtaking, whatever the draw). With ``moving_share`` = 0 no extra number is
  drawn: the static sets are those of earlier versions.

Draws whose start is closer than ``min_gap_m`` (default 2 m) to an obstacle, or whose obstacles
are closer than 2 m to each other, are rejected and redrawn (the redraws come from the same
generator). The defaults are ``scenario=random_encounters`` (the safety report's set, which
includes encounters no manoeuvre avoids: :mod:`safeguard_nn.scoring.avoidability`); the
training mix (``scenario=mixed_train``, :mod:`safeguard_nn.scenarios.mixed`) draws 1–3
obstacles at least 10 m from the start.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor

from safeguard_nn.errors import ConfigError
from safeguard_nn.geometry import paths
from safeguard_nn.geometry.paths import Path
from safeguard_nn.scenarios.encounter_set import Encounter, encounter_scenario_set
from safeguard_nn.scenarios.sets import ScenarioSet

__all__ = ["MIN_GAP_M", "MovingDraw", "random_encounter_set", "random_encounters"]

#: Minimum clearance of the start from every obstacle and between two obstacles [m].
MIN_GAP_M = 2.0
_MAX_TRIES = 1000


class _Draw:
    """Scalar draws from one generator."""

    def __init__(self, seed: int) -> None:
        self.g = torch.Generator().manual_seed(int(seed))

    def uniform(self, lo: float, hi: float) -> float:
        return lo + (hi - lo) * float(torch.rand((), generator=self.g, dtype=torch.float64))

    def integer(self, lo: int, hi: int) -> int:
        """Uniform integer in [lo, hi]."""
        return int(torch.randint(lo, hi + 1, (1,), generator=self.g))


def _random_path(d: _Draw) -> Path:
    kind = d.integer(0, 2)
    psi = d.uniform(-math.pi, math.pi)
    if kind == 0:
        return paths.line([0.0, 0.0], psi)
    if kind == 1:
        radius = d.uniform(30.0, 80.0)
        clockwise = d.uniform(0.0, 1.0) < 0.5
        # θ = 0 at the origin, moving in direction psi: the centre lies abeam.
        beta = psi - math.pi / 2 if clockwise else psi + math.pi / 2  # bearing centre → origin
        center = [-radius * math.cos(beta), -radius * math.sin(beta)]
        return paths.circle(center, radius, clockwise, start_angle=beta)
    points = [(0.0, 0.0)]
    direction = psi
    for _ in range(d.integer(3, 5) - 1):
        length = d.uniform(30.0, 60.0)
        n, e = points[-1]
        points.append((n + length * math.cos(direction), e + length * math.sin(direction)))
        direction += math.radians(d.uniform(-60.0, 60.0))
    return paths.waypoints([list(p) for p in points])


def _frame(path: Path, theta: float) -> tuple[Tensor, Tensor]:
    """Point p_r(θ) and the unit normal (tangent turned +90°) of a one-path batch."""
    p, t = path.evaluate(torch.tensor([theta], dtype=torch.float64))
    return p[0], torch.stack((-t[0, 1], t[0, 0]))


@dataclass(frozen=True)
class MovingDraw:
    """Share of moving obstacles and their speed range (module docstring)."""

    share: float = 0.0
    speed_mps: tuple[float, float] = (0.3, 1.5)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.share) and 0.0 <= self.share <= 1.0):
            raise ConfigError(f"scenario.moving_share must be in [0, 1], got {self.share}")
        lo, hi = self.speed_mps
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
            raise ConfigError(
                f"scenario.moving_speed_mps must be [lo, hi] with 0 <= lo <= hi, got {[lo, hi]}"
            )


def _draw_encounter(
    d: _Draw,
    current_speed_max: float,
    label: str,
    max_obstacles: int,
    min_gap_m: float,
    moving: MovingDraw,
) -> Encounter | None:
    path = _random_path(d)
    obstacles: list[tuple[float, float, float]] = []
    meeting: list[tuple[float, float, float]] = []  # (θ_o, speed, direction) of movers
    theta = d.uniform(25.0, 50.0)
    for j in range(d.integer(1, max_obstacles)):
        if j:
            theta += d.uniform(35.0, 60.0)
        r = d.uniform(3.0, 10.0)
        point, normal = _frame(path, theta)
        c = point + d.uniform(-0.5, 0.5) * r * normal
        obstacles.append((float(c[0]), float(c[1]), r))
        if moving.share > 0:
            moves = d.uniform(0.0, 1.0) < moving.share
            u, chi = d.uniform(*moving.speed_mps), d.uniform(-math.pi, math.pi)
            meeting.append((theta, u, chi) if moves else (theta, 0.0, 0.0))
    p0, n0 = _frame(path, 0.0)
    start_t = p0 + d.uniform(-5.0, 5.0) * n0
    start = (float(start_t[0]), float(start_t[1]))
    _, tangent = path.evaluate(torch.zeros(1, dtype=torch.float64))
    heading = math.atan2(float(tangent[0, 1]), float(tangent[0, 0]))
    heading += math.radians(d.uniform(-45.0, 45.0))
    speed = d.uniform(1.4, 4.0)
    current = (0.0, 0.0)
    if current_speed_max > 0:
        cs, cd = d.uniform(0.0, current_speed_max), d.uniform(-math.pi, math.pi)
        current = (cs * math.cos(cd), cs * math.sin(cd))
    velocity: tuple[tuple[float, float], ...] = ()
    if meeting:
        velocity = tuple((u * math.cos(chi), u * math.sin(chi)) for _, u, chi in meeting)
        obstacles = [
            (n - th / speed * w[0], e - th / speed * w[1], r)
            for (n, e, r), (th, _, _), w in zip(obstacles, meeting, velocity, strict=True)
        ]
    if any(math.dist(start, o[:2]) - o[2] < min_gap_m for o in obstacles):
        return None
    for i, (n1, e1, r1) in enumerate(obstacles):
        for n2, e2, r2 in obstacles[i + 1 :]:
            if math.dist((n1, e1), (n2, e2)) - r1 - r2 < MIN_GAP_M:
                return None
    return Encounter(start, path, tuple(obstacles), heading, None, speed, current, label, velocity)


def random_encounters(
    count: int,
    seed: int,
    current_speed_max: float = 0.0,
    max_obstacles: int = 2,
    min_gap_m: float = MIN_GAP_M,
    moving: MovingDraw | None = None,
) -> list[Encounter]:
    """``count`` random encounters drawn as described in the module docstring.

    Raises:
        ConfigError: count < 1, max_obstacles < 1, min_gap_m < 0 or a negative/non-finite
            ``current_speed_max``.
    """
    if int(count) < 1:
        raise ConfigError(f"scenario.count must be >= 1, got {count}")
    if int(max_obstacles) < 1:
        raise ConfigError(f"scenario.max_obstacles must be >= 1, got {max_obstacles}")
    if not (math.isfinite(min_gap_m) and min_gap_m >= 0):
        raise ConfigError(f"scenario.min_gap_m must be >= 0, got {min_gap_m}")
    if not (math.isfinite(current_speed_max) and current_speed_max >= 0):
        raise ConfigError(f"scenario.current_speed_max must be >= 0, got {current_speed_max}")
    d = _Draw(seed)
    out: list[Encounter] = []
    for i in range(int(count)):
        for _ in range(_MAX_TRIES):
            enc = _draw_encounter(
                d,
                current_speed_max,
                f"random[{i}]",
                int(max_obstacles),
                float(min_gap_m),
                moving if moving is not None else MovingDraw(),
            )
            if enc is not None:
                out.append(enc)
                break
        else:  # pragma: no cover - the rejection rate is a few per cent
            raise RuntimeError(f"no admissible random encounter after {_MAX_TRIES} draws")
    return out


def random_encounter_set(
    count: int,
    seed: int,
    current_speed_max: float,
    steady_speed: Callable[[Tensor], Tensor],
    force_for_speed: Callable[[Tensor], Tensor],
    vehicle: str = "otter",
    max_obstacles: int = 2,
    min_gap_m: float = MIN_GAP_M,
    moving: MovingDraw | None = None,
) -> ScenarioSet:
    """The :class:`ScenarioSet` of :func:`random_encounters` (forces from the Otter's steady
    state, see :func:`~safeguard_nn.scenarios.encounter_set.encounter_scenario_set`).

    Raises:
        ConfigError: invalid count/current, or a current with ``vehicle="unicycle"``.
    """
    if vehicle != "otter" and current_speed_max > 0:
        raise ConfigError(
            f"scenario.current_speed_max={current_speed_max:g} needs vehicle=otter "
            f"(the unicycle has no current), got vehicle.name={vehicle!r}"
        )
    encounters = random_encounters(count, seed, current_speed_max, max_obstacles, min_gap_m, moving)
    name = f"random_encounters_{count}_seed{seed}"
    if moving is not None and moving.share > 0:
        name += f"_moving{moving.share:g}"
    return encounter_scenario_set(encounters, name, steady_speed, force_for_speed, vehicle)
