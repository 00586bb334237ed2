"""One encounter (start, path, obstacles, speed or force, current) and batches of them as a
:class:`~safeguard_nn.scenarios.sets.ScenarioSet`.

Used by the encounter files (:mod:`safeguard_nn.scenarios.files`, ``scenario=file``) and the random
encounters (:mod:`safeguard_nn.scenarios.random`, ``scenario=random_encounters``). Everything
here is SI with angles in radians.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from safeguard_nn.errors import ConfigError
from safeguard_nn.geometry import paths
from safeguard_nn.geometry.paths import Path
from safeguard_nn.scenarios.sets import ScenarioSet

log = logging.getLogger(__name__)

__all__ = [
    "OTTER_FORCE_RANGE_N",
    "OTTER_SPEED_RANGE_MPS",
    "Encounter",
    "encounter_scenario_set",
]

#: Surge forces [N] and steady surge speeds [m/s] for which the Otter's steady state (the start
#: state of every Otter scenario) is computed reliably; beyond ≈ 350 N / 5 m/s the Newton
#: iteration of :func:`safeguard_nn.vehicles.otter.equilibrium.steady_state` stops converging.
OTTER_FORCE_RANGE_N = (10.0, 340.0)
OTTER_SPEED_RANGE_MPS = (0.2, 4.8)


@dataclass(frozen=True)
class Encounter:
    """One encounter, in SI units and radians.

    Attributes:
        start: NED start position [m].
        path: the reference path (a batch of one).
        obstacles: rows (north, east, radius) [m], at least one.
        heading: initial heading (= course for the unicycle) [rad]; None: the path's direction
            at the start's projection onto the path.
        surge_force: constant surge force [N] (exactly one of ``surge_force`` and ``speed``).
        speed: steady surge speed (Otter) / speed over ground (unicycle) [m/s].
        current: ocean-current velocity (north, east) [m/s] (Otter only).
        label: human-readable label.
        obstacle_velocity: one constant NED velocity (v_north, v_east) [m/s] per obstacle (the
            disc's centre at time t is centre + t·velocity); empty: every obstacle is static.
    """

    start: tuple[float, float]
    path: Path
    obstacles: tuple[tuple[float, float, float], ...]
    heading: float | None = None
    surge_force: float | None = None
    speed: float | None = None
    current: tuple[float, float] = (0.0, 0.0)
    label: str = ""
    obstacle_velocity: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        if self.obstacle_velocity and len(self.obstacle_velocity) != len(self.obstacles):
            raise ConfigError(
                f"{len(self.obstacle_velocity)} obstacle velocities for "
                f"{len(self.obstacles)} obstacles"
            )

    def velocities(self) -> list[tuple[float, float]]:
        """One velocity per obstacle [m/s] (zeros where none is given)."""
        return list(self.obstacle_velocity) or [(0.0, 0.0)] * len(self.obstacles)


def _check_range(
    values: Tensor, index: Sequence[int], lo: float, hi: float, what: str, unit: str
) -> None:
    bad = [(i, float(v)) for i, v in zip(index, values, strict=True) if not lo <= float(v) <= hi]
    if bad:
        i, v = bad[0]
        raise ConfigError(
            f"encounters[{i}].{what} = {v:g} {unit} is outside the Otter's steady-state range "
            f"[{lo:g}, {hi:g}] {unit}"
        )


def _forces_and_speeds(
    encounters: Sequence[Encounter],
    steady_speed: Callable[[Tensor], Tensor],
    force_for_speed: Callable[[Tensor], Tensor],
    vehicle: str,
) -> tuple[Tensor, Tensor]:
    """(S,) forces [N] and speeds [m/s]: the given one of each pair and the Otter's conversion.

    For the unicycle a speed outside the Otter's range is allowed; its force is then NaN.
    """
    f64 = torch.float64
    s = len(encounters)
    force = torch.full((s,), math.nan, dtype=f64)
    speed = torch.full((s,), math.nan, dtype=f64)
    by_force = [i for i, e in enumerate(encounters) if e.surge_force is not None]
    by_speed = [i for i, e in enumerate(encounters) if e.surge_force is None]
    if by_force:
        f = torch.tensor([encounters[i].surge_force for i in by_force], dtype=f64)
        _check_range(f, by_force, *OTTER_FORCE_RANGE_N, "surge_force", "N")
        force[by_force] = f
        speed[by_force] = steady_speed(f).to(f64)
    if by_speed:
        v = torch.tensor([encounters[i].speed for i in by_speed], dtype=f64)
        lo, hi = OTTER_SPEED_RANGE_MPS
        if vehicle == "otter":
            _check_range(v, by_speed, lo, hi, "speed", "m/s")
        speed[by_speed] = v
        inside = [i for i, x in zip(by_speed, v.tolist(), strict=True) if lo <= x <= hi]
        if inside:
            force[inside] = force_for_speed(speed[inside]).to(f64)
            reached = steady_speed(force[inside]).to(f64)
            error = (reached - speed[inside]).abs()
            saturated = torch.zeros_like(error, dtype=torch.bool)
            if bool((error > 1e-6).any()):
                # A map that saturates (the propellers' largest surge force) gives its top force
                # below the top of the range: those encounters run at the speed it reaches.
                top = force_for_speed(torch.tensor([hi], dtype=f64)).to(f64)
                saturated = (force[inside] >= top) & (reached < speed[inside])
                error = torch.where(saturated, 0.0, error)
            if bool((error > 1e-6).any()):
                k = inside[int(error.argmax())]
                raise ConfigError(
                    f"encounters[{k}].speed = {float(speed[k]):g} m/s: no Otter steady state "
                    "found for it"
                )
            speed[inside] = torch.where(saturated, reached, speed[inside])
    return force, speed


def encounter_scenario_set(
    encounters: Sequence[Encounter],
    name: str,
    steady_speed: Callable[[Tensor], Tensor],
    force_for_speed: Callable[[Tensor], Tensor],
    vehicle: str = "otter",
    source: str = "",
) -> ScenarioSet:
    """Batch encounters into a :class:`ScenarioSet`.

    θ₀ is the start's projection onto its path (``path.project``); a missing heading is the
    path's direction there. Obstacle lists are padded to the longest one by repeating each
    encounter's last obstacle (a duplicate never changes the max-B obstacle the safeguard acts
    on, nor any clearance). Forces and speeds are related through the configured Otter's steady
    state, as in :func:`safeguard_nn.assembly.build.build_scenarios`.

    Args:
        encounters: the encounters (at least one).
        name: the set's name.
        steady_speed: surge force [N] → the Otter's steady surge speed [m/s].
        force_for_speed: speed [m/s] → the surge force [N] with that steady speed.
        vehicle: "otter" or "unicycle". The unicycle has no hydrodynamics: its currents are
            set to zero (with a logged warning). Otter speeds and forces must lie in
            :data:`OTTER_SPEED_RANGE_MPS` and :data:`OTTER_FORCE_RANGE_N`.
        source: prefix of error messages (e.g. the encounter file's name).

    Raises:
        ConfigError: naming the encounter and the field.
    """
    try:
        return _assemble(encounters, name, steady_speed, force_for_speed, vehicle)
    except ConfigError as err:
        raise ConfigError(f"{source}: {err}" if source else str(err)) from err


def _assemble(
    encounters: Sequence[Encounter],
    name: str,
    steady_speed: Callable[[Tensor], Tensor],
    force_for_speed: Callable[[Tensor], Tensor],
    vehicle: str,
) -> ScenarioSet:
    if not encounters:
        raise ConfigError(f"scenario set {name!r} has no encounters")
    f64 = torch.float64
    current = torch.tensor([e.current for e in encounters], dtype=f64)
    if vehicle != "otter" and bool((current != 0).any()):
        log.warning(
            "%s: vehicle %s has no hydrodynamics; the currents of encounters %s are ignored",
            name,
            vehicle,
            torch.nonzero((current != 0).any(dim=1)).flatten().tolist(),
        )
        current = torch.zeros_like(current)
    path = paths.concat([e.path.to(f64) for e in encounters])
    start = torch.tensor([e.start for e in encounters], dtype=f64)
    theta0 = path.project(start)
    tangent = path.tangent(theta0)
    along_path = torch.atan2(tangent[:, 1], tangent[:, 0])
    given = torch.tensor(
        [math.nan if e.heading is None else e.heading for e in encounters], dtype=f64
    )
    heading = torch.where(torch.isnan(given), along_path, given)
    k = max(len(e.obstacles) for e in encounters)
    obstacles = torch.tensor(
        [list(e.obstacles) + [e.obstacles[-1]] * (k - len(e.obstacles)) for e in encounters],
        dtype=f64,
    )
    velocity = torch.tensor(
        [e.velocities() + [e.velocities()[-1]] * (k - len(e.obstacles)) for e in encounters],
        dtype=f64,
    )
    force, speed = _forces_and_speeds(encounters, steady_speed, force_for_speed, vehicle)
    return ScenarioSet(
        name=name,
        start=start,
        heading=heading,
        path=path,
        theta0=theta0,
        obstacles=obstacles,
        surge_force=force,
        speed=speed,
        current=current,
        labels=tuple(e.label or f"encounter {i}" for i, e in enumerate(encounters)),
        obstacle_velocity=velocity,
    )
