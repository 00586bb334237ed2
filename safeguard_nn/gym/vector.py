"""The batched vector environments: N encounters stepped at once in one torch batch.

``gymnasium.make_vec("safeguard_nn/UnicycleEncounter-v0", num_envs=N, ...)`` builds
:class:`UnicycleEncounterVectorEnv` (the registered ``vector_entry_point``; likewise the Otter).
Each sub-environment is one slot of :class:`~safeguard_nn.gym.core.EncounterBatch`; its
observations, rewards and infos equal those of N single environments stepped with the same
actions (the single environment is the core's case N = 1).

Autoreset: ``NEXT_STEP`` by default (gymnasium 1.x's default): the step after a sub-environment
terminated or truncated resets it, ignores its action and returns its first observation with
reward 0. ``autoreset_mode="same_step"`` resets it in the step that ends the episode and puts the
last observation and info under ``info["final_obs"]`` / ``info["final_info"]``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from safeguard_nn.errors import ConfigError
from safeguard_nn.gym.core import EncounterBatch, StepResult
from safeguard_nn.gym.envs import EnvOptions, action_space, observation_space

__all__ = ["EncounterVectorEnv", "OtterEncounterVectorEnv", "UnicycleEncounterVectorEnv"]

_MODES = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}


def _vector_info(result: StepResult, mask: np.ndarray | None = None) -> dict[str, Any]:
    """Gymnasium's vector info: every key an array over the sub-environments plus ``_key``."""
    n = len(result.reward)
    present = np.ones(n, dtype=bool) if mask is None else mask
    info: dict[str, Any] = {}
    for key, value in result.info.items():
        info[key] = value.copy()
        info[f"_{key}"] = present.copy()
    return info


def _select(result: StepResult, rows: np.ndarray, into: StepResult) -> None:
    """Overwrite ``into``'s rows ``rows`` with those of ``result`` (in place)."""
    into.obs[rows] = result.obs[rows]
    into.reward[rows] = result.reward[rows]
    into.terminated[rows] = result.terminated[rows]
    into.truncated[rows] = result.truncated[rows]
    for key, value in result.info.items():
        into.info[key][rows] = value[rows]


class EncounterVectorEnv(VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """N encounter environments in one batch (keyword arguments of
    :class:`~safeguard_nn.gym.envs.EnvOptions`, plus ``num_envs`` and ``autoreset_mode``).

    ``reset(seed=s)`` seeds sub-environment i with s + i (a list: one seed each), as
    :class:`gymnasium.vector.SyncVectorEnv` does; ``options={"encounters": [j₀, …]}`` starts
    given encounters, ``options={"reset_mask": mask}`` resets only the masked ones.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012 - gymnasium's attribute (an instance's copy)
        "render_modes": [],
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }
    vehicle: ClassVar[str] = ""

    def __init__(
        self,
        num_envs: int = 1,
        autoreset_mode: str = "next_step",
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        if render_mode is not None:
            raise ConfigError(f"the encounter environments do not render, got {render_mode!r}")
        if autoreset_mode not in _MODES:
            raise ConfigError(f"autoreset_mode must be one of {sorted(_MODES)}")
        self.render_mode = render_mode
        self.options = EnvOptions(**kwargs)
        self.world = self.options.world(self.vehicle)
        self.core = EncounterBatch(self.world, int(num_envs), self.options.control())
        self.num_envs = int(num_envs)
        self.autoreset_mode = _MODES[autoreset_mode]
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        self.single_observation_space = observation_space(self.core)
        self.single_action_space = action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs: list[np.random.Generator] = []
        self._autoreset = np.zeros(self.num_envs, dtype=bool)

    def _seed(self, seed: int | list[int | None] | None) -> None:
        n = self.num_envs
        if seed is None and self._rngs:
            return
        seeds: list[int | None]
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(n)]
        else:
            seeds = list(seed)
        if len(seeds) != n:
            raise ValueError(f"{len(seeds)} seeds for {n} sub-environments")
        self._rngs = [seeding.np_random(s)[0] for s in seeds]

    def _draw(self, slots: np.ndarray) -> np.ndarray:
        return np.asarray([int(self._rngs[i].integers(self.world.size)) for i in slots])

    def reset(
        self,
        *,
        seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-environment (or those of ``options["reset_mask"]``)."""
        if isinstance(seed, int):
            super().reset(seed=seed)
        self._seed(seed)
        opts = dict(options or {})
        mask = opts.get("reset_mask")
        slots = np.arange(self.num_envs) if mask is None else np.flatnonzero(np.asarray(mask))
        given = opts.get("encounters")
        if given is not None:
            encounters = np.asarray(given, dtype=np.int64).reshape(-1)
            if mask is None and len(encounters) != len(slots):
                raise ValueError(f"{len(encounters)} encounters for {len(slots)} environments")
            if mask is not None and len(encounters) == self.num_envs:
                encounters = encounters[slots]
        else:
            encounters = self._draw(slots)
        self.core.reset_slots(slots, encounters)
        self._autoreset[slots] = False
        result = self.core.observe()
        return result.obs.copy(), _vector_info(result)

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every sub-environment for one control interval (autoreset: module doc)."""
        if not self._rngs:
            raise RuntimeError("call reset() before step()")
        actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs)
        result = self.core.step(actions)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            rows = np.flatnonzero(self._autoreset)
            if len(rows):
                self.core.reset_slots(rows, self._draw(rows))
                _select(self.core.observe(), rows, result)
            info = _vector_info(result)
            self._autoreset = result.terminated | result.truncated
        else:
            done = result.terminated | result.truncated
            info = _vector_info(result)
            rows = np.flatnonzero(done)
            if len(rows):
                final_obs = np.empty(self.num_envs, dtype=object)
                for i in rows:
                    final_obs[i] = result.obs[i].copy()
                info["final_obs"], info["_final_obs"] = final_obs, done.copy()
                info["final_info"], info["_final_info"] = _vector_info(result, done), done.copy()
                self.core.reset_slots(rows, self._draw(rows))
                fresh = self.core.observe()
                result.obs[rows] = fresh.obs[rows]
                for key, value in fresh.info.items():
                    info[key][rows] = value[rows]
            self._autoreset[:] = False
        return (
            result.obs.copy(),
            result.reward.copy(),
            result.terminated.copy(),
            result.truncated.copy(),
            info,
        )

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release."""


class UnicycleEncounterVectorEnv(EncounterVectorEnv):
    """The vector form of ``safeguard_nn/UnicycleEncounter-v0``."""

    vehicle: ClassVar[str] = "unicycle"


class OtterEncounterVectorEnv(EncounterVectorEnv):
    """The vector form of ``safeguard_nn/OtterEncounter-v0``."""

    vehicle: ClassVar[str] = "otter"
