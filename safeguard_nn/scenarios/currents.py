"""Ocean currents on scenario sets: constant currents, tiling over currents, per-iteration draws.

Beyond the paper (issue 8, point 3). Everything here is SI with angles in radians; degrees exist
only in the config keys named ``_deg`` (converted in :func:`configured_currents`).

- :func:`current_vector`: a current of speed V [m/s] flowing *towards* β [rad] is the NED
  velocity V·(cos β, sin β) (the convention of the encounter files and of the Otter model).
- :func:`with_currents`: a scenario set repeated once per current (``scenario.currents``).
- :func:`random_currents`: the per-scenario currents of one training iteration
  (``scenario.randomise_current``): speed U(0, V_max), direction U(−π, π), drawn from a numpy
  generator seeded with ``(seed, iteration)``, so the draw of iteration k is the same in a fresh
  and in a resumed run and needs no generator state in the checkpoint.
- :func:`relative_steady_velocity`: the BODY velocity change that makes a still-water steady
  state the steady state *relative to the water* (ν_r = ν − ν_c unchanged).
- :func:`safeguard_nn.sim.setup.apply_current` (not here: it edits a built simulation) writes
  new currents into a built setup in place.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import torch
from torch import Tensor

from safeguard_nn.geometry.paths import concat
from safeguard_nn.geometry.plane import rotate_T, unit
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.vehicles.otter.model import OtterState

log = logging.getLogger(__name__)

__all__ = [
    "configured_currents",
    "current_vector",
    "random_currents",
    "relative_steady_velocity",
    "start_in_current",
    "with_currents",
]


def current_vector(speed_mps: float, direction_rad: float) -> tuple[float, float]:
    """NED velocity (north, east) [m/s] of a current of ``speed_mps`` towards ``direction_rad``."""
    return speed_mps * math.cos(direction_rad), speed_mps * math.sin(direction_rad)


def configured_currents(entries: Sequence[Any]) -> list[tuple[float, float]]:
    """``scenario.currents`` entries ``{speed_mps, direction_deg}`` → NED vectors [m/s].

    Raises:
        ValueError: a negative or non-finite speed, or a non-finite direction (the message
            names the entry).
    """
    out = []
    for i, entry in enumerate(entries):
        speed, direction = float(entry.speed_mps), float(entry.direction_deg)
        if not (math.isfinite(speed) and speed >= 0):
            raise ValueError(f"scenario.currents[{i}].speed_mps must be >= 0, got {speed}")
        if not math.isfinite(direction):
            raise ValueError(
                f"scenario.currents[{i}].direction_deg must be finite, got {direction}"
            )
        out.append(current_vector(speed, math.radians(direction)))
    return out


def with_currents(sc: ScenarioSet, currents: Sequence[tuple[float, float]]) -> ScenarioSet:
    """The set repeated once per current: scenario ``c·S + i`` is scenario i under current c.

    Args:
        sc: S scenarios (their own currents are replaced).
        currents: C ≥ 1 NED current velocities [m/s]; with C = 1 every scenario gets that current.

    Returns:
        C·S scenarios; labels get a suffix ``| current V m/s → β°``.
    """
    if not currents:
        return sc
    n, s = len(currents), len(sc)
    vec = torch.tensor(list(currents), dtype=sc.current.dtype)
    labels = []
    for cn, ce in currents:
        speed, direction = math.hypot(cn, ce), math.degrees(math.atan2(ce, cn))
        labels += [f"{label} | current {speed:.2g} m/s → {direction:.0f}°" for label in sc.labels]
    return replace(
        sc,
        name=f"{sc.name}_currents{n}" if n > 1 else f"{sc.name}_current",
        start=sc.start.repeat(n, 1),
        heading=sc.heading.repeat(n),
        path=concat([sc.path] * n),
        theta0=sc.theta0.repeat(n),
        obstacles=sc.obstacles.repeat(n, 1, 1),
        obstacle_velocity=sc.obstacle_velocity.repeat(n, 1, 1),
        surge_force=sc.surge_force.repeat(n),
        speed=sc.speed.repeat(n),
        current=vec.repeat_interleave(s, dim=0),
        labels=tuple(labels),
    )


def random_currents(
    count: int, max_speed_mps: float, seed: int, iteration: int, dtype: torch.dtype = torch.float64
) -> Tensor:
    """Per-scenario currents (count, 2) NED [m/s] of training iteration ``iteration``.

    Speed U(0, ``max_speed_mps``), direction U(−π, π) (where it flows towards), independent
    per scenario; a pure function of (count, max_speed_mps, seed, iteration).
    """
    rng = np.random.default_rng([int(seed), int(iteration)])
    speed = rng.uniform(0.0, float(max_speed_mps), size=int(count))
    direction = rng.uniform(-math.pi, math.pi, size=int(count))
    vec = np.stack((speed * np.cos(direction), speed * np.sin(direction)), axis=-1)
    return torch.from_numpy(vec).to(dtype)


def relative_steady_velocity(current: Tensor, heading: Tensor) -> Tensor:
    """BODY (u_c, v_c) (S, 2) [m/s] of NED currents (S, 2) at headings ψ (S,) [rad].

    The Otter model rotates the current into BODY with the yaw angle only (PVS convention), so a
    still-water steady state plus (u_c, v_c) on (u, v) has the same relative velocity ν_r and
    hence ν̇ = 0: the vessel starts drifting with the current at its steady speed through the
    water instead of being accelerated by it. (The start is not exactly horizontal: at the
    steady trim θ ≈ −1.5° a surge drift u_c has a vertical component u_c·sin θ, which settles
    within a few seconds; the yaw-only rotation of the model ignores it.)
    """
    return rotate_T(unit(heading), current)


def start_in_current(x_otter: Tensor, current: Tensor, heading: Tensor) -> Tensor:
    """Still-water steady states (S, 13) → the steady states relative to the water in ``current``.

    Adds :func:`relative_steady_velocity` to the BODY (u, v) of the Otter states (a copy).
    """
    x = x_otter.clone()
    uv = OtterState.NU.start
    x[..., uv : uv + 2] += relative_steady_velocity(current.to(x.dtype), heading.to(x.dtype))
    return x
