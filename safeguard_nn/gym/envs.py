"""The single encounter environments: one encounter per episode, the case N = 1 of the core.

``gymnasium.make("safeguard_nn/UnicycleEncounter-v0", scenario="random_encounters", count=100)``
and ``gymnasium.make("safeguard_nn/OtterEncounter-v0", ...)`` (after ``import safeguard_nn.gym``)
build :class:`UnicycleEncounterEnv` / :class:`OtterEncounterEnv`. Spaces, reward and
termination: docs/gym.md and :mod:`safeguard_nn.gym.core`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from safeguard_nn.errors import ConfigError
from safeguard_nn.gym.core import Control, EncounterBatch, StepResult
from safeguard_nn.gym.world import World, build_world
from safeguard_nn.scenarios.sets import ScenarioSet

__all__ = [
    "EncounterEnv",
    "EnvOptions",
    "OtterEncounterEnv",
    "UnicycleEncounterEnv",
    "action_space",
    "observation_space",
]


@dataclass(frozen=True)
class EnvOptions:
    """The keyword arguments every encounter environment takes (docs/gym.md).

    Attributes:
        scenario: a ``conf/scenario`` group name, an encounter file, or a ScenarioSet.
        count, seed: ``scenario.count`` / ``scenario.seed`` of random encounters (None: the
            config's). ``seed`` draws the encounters; ``reset(seed=…)`` picks among them.
        overrides: further Hydra overrides of ``conf/train.yaml``.
        control_interval_s, action, max_offset_rad, reward_on, entry_penalty:
            :class:`~safeguard_nn.gym.core.Control`.
    """

    scenario: str | os.PathLike[str] | ScenarioSet = "random_encounters"
    count: int | None = None
    seed: int | None = None
    overrides: Sequence[str] = field(default_factory=tuple)
    control_interval_s: float = Control.interval_s  # the defaults are Control's
    action: str = Control.action
    max_offset_rad: float = Control.max_offset_rad
    reward_on: str = Control.reward_on
    entry_penalty: float = Control.entry_penalty

    def control(self) -> Control:
        """The :class:`~safeguard_nn.gym.core.Control` of these options."""
        return Control(
            float(self.control_interval_s),
            str(self.action),
            float(self.max_offset_rad),
            str(self.reward_on),
            float(self.entry_penalty),
        )

    def world(self, vehicle: str) -> World:
        """The encounters of these options for ``vehicle``."""
        if isinstance(self.overrides, str):
            raise ConfigError("overrides must be a list of strings, not one string")
        return build_world(vehicle, self.scenario, self.count, self.seed, list(self.overrides))


def observation_space(core: EncounterBatch) -> spaces.Box:
    """The Box of one observation (float32, bounds of
    :func:`~safeguard_nn.gym.observation.observation_bounds`)."""
    low, high = core.bounds
    return spaces.Box(low=low, high=high, dtype=np.float32)


def action_space() -> spaces.Box:
    """The Box of one action: a ∈ [−1, 1] (float32), scaled to δ or χ_c by the core."""
    return spaces.Box(low=-1.0, high=1.0, shape=(1,), dtype=np.float32)


def single_info(result: StepResult, i: int = 0) -> dict[str, Any]:
    """Slot ``i`` of a result's info as Python scalars (``position_m``: a (2,) array)."""
    out: dict[str, Any] = {}
    for key, value in result.info.items():
        v = value[i]
        if isinstance(v, np.ndarray):
            out[key] = v.copy()
        elif isinstance(v, np.bool_):
            out[key] = bool(v)
        elif isinstance(v, np.integer):
            out[key] = int(v)
        else:
            out[key] = float(v)
    return out


class EncounterEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """One encounter per episode; the vehicle follows the course commanded by the action.

    ``reset(seed=…, options={"encounter": j})`` starts encounter j of the world (default: one
    drawn with the environment's ``np_random``, so a seed fixes it). Each ``step(action)``
    holds the command for ``control_interval_s``; the episode terminates on entry into an
    obstacle (true radius, :func:`~safeguard_nn.geometry.obstacles.entered`) and truncates at
    the horizon ``sim.horizon_s``. Keyword arguments: :class:`EnvOptions`.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 - gymnasium's attribute
    vehicle: ClassVar[str] = ""

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        if render_mode is not None:
            raise ConfigError(f"the encounter environments do not render, got {render_mode!r}")
        self.render_mode = render_mode
        self.options = EnvOptions(**kwargs)
        self.world = self.options.world(self.vehicle)
        self.core = EncounterBatch(self.world, 1, self.options.control())
        self.observation_space = observation_space(self.core)
        self.action_space = action_space()
        self._done = True

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an encounter (``options["encounter"]``, or one drawn from ``np_random``)."""
        super().reset(seed=seed)
        chosen = None if options is None else options.get("encounter")
        if chosen is None:
            chosen = int(self.np_random.integers(self.world.size))
        self.core.reset_slots(np.zeros(1, dtype=np.int64), np.asarray([int(chosen)]))
        self._done = False
        result = self.core.observe()
        return result.obs[0].copy(), single_info(result)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Hold ``action`` (shape (1,), in [−1, 1]) for one control interval."""
        if self._done:
            raise gymnasium.error.ResetNeeded("call reset() before step() (episode over)")
        result = self.core.step(np.asarray(action, dtype=np.float64).reshape(1))
        terminated, truncated = bool(result.terminated[0]), bool(result.truncated[0])
        self._done = terminated or truncated
        reward = float(result.reward[0])
        return result.obs[0].copy(), reward, terminated, truncated, single_info(result)

    def close(self) -> None:
        """Nothing to release (idempotent)."""


class UnicycleEncounterEnv(EncounterEnv):
    """``safeguard_nn/UnicycleEncounter-v0``: the unicycle ṗ = v·z (eq. 1)."""

    vehicle: ClassVar[str] = "unicycle"


class OtterEncounterEnv(EncounterEnv):
    """``safeguard_nn/OtterEncounter-v0``: the 6-DOF Otter with its course autopilot."""

    vehicle: ClassVar[str] = "otter"
