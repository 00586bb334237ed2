"""The obstacles' motion in a built closed loop, from a config (docs/moving_obstacles.md):
velocities and COLREG sides."""

from __future__ import annotations

from torch import Tensor

from safeguard_nn.config.scenario_kinds import RandomDrawScenario
from safeguard_nn.config.schema import RunConfig
from safeguard_nn.guidance.colreg import classify, required_side
from safeguard_nn.scenarios.sets import ScenarioSet

__all__ = ["colreg_sides", "obstacle_motion"]


def obstacle_motion(cfg: RunConfig, sc: ScenarioSet) -> tuple[Tensor | None, Tensor | None]:
    """The closed loop's obstacle velocities and COLREG sides for ``sc``.

    Velocities (S, K, 2) when any obstacle of ``sc`` moves or the scenario config draws moving
    obstacles (``scenario.moving_share`` > 0: every redraw of a training mix keeps the clock
    state), else None (the static law, bit for bit). Sides (S, K) with ``safeguard.side=colreg``
    and moving obstacles: :func:`safeguard_nn.guidance.colreg.required_side` of the situation
    each obstacle poses at t = 0 (:func:`safeguard_nn.guidance.colreg.classify`), else None.
    """
    draws_moving = isinstance(cfg.scenario, RandomDrawScenario) and cfg.scenario.moving_share > 0
    if not (sc.moving or draws_moving):
        return None, None
    velocity = sc.obstacle_velocity
    if str(cfg.safeguard.side) != "colreg":
        return velocity, None
    return velocity, colreg_sides(sc)


def colreg_sides(sc: ScenarioSet) -> Tensor:
    """Side of κ (S, K) per obstacle of ``sc`` under COLREG (−1 starboard, 0 free), from the
    situation at t = 0: own ship at its start, heading and speed."""
    situation = classify(sc.start, sc.heading, sc.speed, sc.obstacles, sc.obstacle_velocity)
    return required_side(situation).to(sc.obstacles.dtype)
