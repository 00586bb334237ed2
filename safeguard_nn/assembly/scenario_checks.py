"""Checks of a built :class:`~safeguard_nn.scenarios.sets.ScenarioSet` before it is simulated
(called by :func:`safeguard_nn.assembly.build.build_setup`): at least one scenario, finite numbers,
positive radii and speeds, and no start inside an obstacle (true radius, at t = 0 for moving
ones). Every problem raises :class:`~safeguard_nn.errors.ConfigError` naming the scenario.
"""

from __future__ import annotations

import logging

import torch

from safeguard_nn.errors import ConfigError
from safeguard_nn.scenarios.sets import ScenarioSet

log = logging.getLogger(__name__)

__all__ = ["validate_scenarios"]


def _first_bad(mask: torch.Tensor) -> int | None:
    """Index of the first scenario (dim 0) where ``mask`` holds anywhere, else None."""
    rows = mask.reshape(mask.shape[0], -1).any(dim=1) if mask.dim() > 1 else mask
    bad = torch.nonzero(rows).flatten()
    return int(bad[0]) if bad.numel() else None


def validate_scenarios(sc: ScenarioSet, vehicle: str, margin: float = 0.0) -> None:
    """Check a built scenario set before it is simulated.

    Args:
        sc: the scenario set.
        vehicle: ``"otter"`` (needs finite positive surge forces) or ``"unicycle"`` (speeds).
        margin: the guidance margin ``guidance.safety_margin_m``; a start inside an
            obstacle's guidance radius (but outside its true radius) is logged as a warning.

    Raises:
        ConfigError: an empty set, a non-finite number, a radius or speed ≤ 0, or a start inside
            an obstacle (true radius), naming the scenario.
    """
    if len(sc) == 0:
        raise ConfigError(f"scenario set {sc.name!r} is empty: nothing to simulate")

    def where(s: int) -> str:
        return f"scenario {s} ({sc.labels[s]}) of set {sc.name!r}"

    p = sc.path
    finite_tables = {
        "start": sc.start,
        "heading": sc.heading,
        "theta0": sc.theta0,
        "obstacles": sc.obstacles,
        "obstacle_velocity": sc.obstacle_velocity,
        "current": sc.current,
        "path.origin": p.origin,
        "path.heading": p.heading,
        "path.curvature": p.curvature,
        "path.start": torch.where(torch.isinf(p.start) & (p.start > 0), 0.0, p.start),
        "speed" if vehicle == "unicycle" else "surge_force": (
            sc.speed if vehicle == "unicycle" else sc.surge_force
        ),
    }
    for name, table in finite_tables.items():
        s = _first_bad(~torch.isfinite(table))
        if s is not None:
            raise ConfigError(f"{where(s)}: {name} must be finite, got {table[s].tolist()}")
    drive = sc.speed if vehicle == "unicycle" else sc.surge_force
    s = _first_bad(drive <= 0)
    if s is not None:
        what = "speed" if vehicle == "unicycle" else "surge_force"
        raise ConfigError(f"{where(s)}: {what} must be > 0, got {float(drive[s]):g}")
    radius = sc.obstacles[..., 2]
    s = _first_bad(radius <= 0)
    if s is not None:
        raise ConfigError(f"{where(s)}: obstacle radius must be > 0, got {radius[s].tolist()}")
    dist = (sc.start.unsqueeze(1) - sc.obstacles[..., :2]).norm(dim=-1)  # (S, K)
    inside = dist <= radius
    s = _first_bad(inside)
    if s is not None:
        k = int(torch.nonzero(inside[s]).flatten()[0])
        n, e, r = sc.obstacles[s, k].tolist()
        raise ConfigError(
            f"{where(s)}: start {sc.start[s].tolist()} lies inside obstacle {k} "
            f"(center [{n:g}, {e:g}], radius {r:g})"
        )
    s = _first_bad(dist <= radius + margin)
    if s is not None:
        log.warning(
            "%s: the start lies within guidance.safety_margin_m = %g m of an obstacle; the "
            "safeguard starts outside its safe set there",
            where(s),
            margin,
        )
