"""The safety filter: κ of eq. (14) on any policy's course command, inside the dynamics.

``SafetyFilter(env)`` (a single environment) and ``VectorSafetyFilter(vec_env)`` (a vector
environment) switch the environment's core to the filtered dynamics: at **every rk4 stage** the
course the vehicle receives is κ(z, z_o(p), s), eq. (14), where z is the policy's command held
over the control interval (it takes the place of the nominal course κ̄ in eq. (14)), z_o and
B the critical obstacle's direction and barrier at that stage's state, and s = σ(B, y) (plus the
moving-obstacle term of :func:`~safeguard_nn.guidance.kappa.moving_threshold` when obstacles
move). The law is :func:`~safeguard_nn.guidance.kappa.safeguard` with the configured side rule,
the function the package's closed loops use (:mod:`safeguard_nn.gym.commanded`).

Why every stage and not once per control step: Theorem 2 is a statement about the continuous-time
closed loop ṗ = v κ(z, z_o(p), σ(B(p))): for every state on the boundary B = 0, Ḃ ≤ −vσ(B) = 0.
A course filtered once and then held for Δt = 0.5 s would be a safe direction only at the
interval's first state; by the next state the obstacle's bearing has changed and the held
course can point into it. Evaluated at every stage, the integrated system is the closed loop (17)
with the policy's course as its nominal course, so the safe set is forward invariant (up to the
rk4 error, ~4e-7 m at the unicycle's 0.02 s step, below the 1e-6 m entry tolerance). For the
Otter the filter is the package's Otter safeguard with the policy's course as nominal course:
measured, not proven (docs/otter_safety.md, docs/gym.md).

σ: ``saturation="tanh"`` with ``a`` (None: the config's ``saturation.a``; the Otter keeps its
floor a ≥ T_a·U and the tracking offset of ``safeguard=otter``), or ``checkpoint=PATH``: a
trained σ_φ (:func:`~safeguard_nn.saturation.checkpoint.load_saturation`; any σ with
Bσ(B) > 0 keeps Theorem 2).
"""

from __future__ import annotations

import logging
import os
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import VectorEnv, VectorWrapper

from safeguard_nn.assembly.build import tanh_saturation
from safeguard_nn.config.schema import TanhSaturationConfig
from safeguard_nn.errors import ConfigError
from safeguard_nn.gym.core import EncounterBatch
from safeguard_nn.gym.world import World
from safeguard_nn.saturation.checkpoint import load_saturation
from safeguard_nn.saturation.laws import Saturation

__all__ = ["SafetyFilter", "VectorSafetyFilter", "core_of", "filter_saturation"]

log = logging.getLogger(__name__)


def filter_saturation(
    world: World,
    saturation: str | Saturation = "tanh",
    a: float | None = None,
    checkpoint: str | os.PathLike[str] | None = None,
) -> Saturation:
    """The filter's σ: a given :class:`~safeguard_nn.saturation.laws.Saturation`, tanh(B/a)
    (:func:`~safeguard_nn.assembly.build.tanh_saturation`), or a checkpoint's σ_φ."""
    if checkpoint is not None:
        if a is not None:
            raise ConfigError("the safety filter takes either a (tanh) or checkpoint, not both")
        sat: Saturation = load_saturation(checkpoint)
        log.info("safety filter: sigma_phi of %s", os.fspath(checkpoint))
        return sat
    if isinstance(saturation, Saturation):
        return saturation
    if saturation != "tanh":
        raise ConfigError(
            f"saturation must be 'tanh' (with a) or a Saturation; for a trained sigma_phi "
            f"pass checkpoint=PATH, got {saturation!r}"
        )
    if a is None:  # the world's tanh, else the tanh kind's default slope
        s = world.cfg.saturation
        a = s.a if isinstance(s, TanhSaturationConfig) else TanhSaturationConfig.a
    value = float(a)
    try:
        return tanh_saturation(world.cfg, value)
    except ValueError as err:
        raise ConfigError(str(err)) from err


def core_of(env: gymnasium.Env[Any, Any] | VectorEnv[Any, Any, Any]) -> EncounterBatch:
    """The :class:`~safeguard_nn.gym.core.EncounterBatch` of an encounter environment."""
    core = getattr(env.unwrapped, "core", None)
    if not isinstance(core, EncounterBatch):
        raise TypeError(
            f"the safety filter wraps the safeguard_nn encounter environments, "
            f"not {type(env.unwrapped).__name__}"
        )
    return core


def _install(
    env: gymnasium.Env[Any, Any] | VectorEnv[Any, Any, Any],
    saturation: str | Saturation,
    a: float | None,
    checkpoint: str | os.PathLike[str] | None,
) -> Saturation:
    core = core_of(env)
    sat = filter_saturation(core.world, saturation, a, checkpoint)
    core.set_filter(sat)
    return sat


class SafetyFilter(
    gymnasium.Wrapper[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    gymnasium.utils.RecordConstructorArgs,
):
    """Run a single encounter environment under the safety filter (module docstring).

    Args:
        env: a ``safeguard_nn/…Encounter-v0`` environment (wrapped or not).
        saturation: ``"tanh"`` or a Saturation.
        a: tanh's slope parameter a [m] (None: the config's ``saturation.a``).
        checkpoint: a checkpoint file whose σ_φ the filter uses instead.

    The filter acts inside the wrapped environment's dynamics (that is where κ must act); the
    wrapper changes nothing else. ``info["filtered"]`` reports the largest angle [rad] between
    the command and the course applied during the last step.
    """

    def __init__(
        self,
        env: gymnasium.Env[np.ndarray, np.ndarray],
        saturation: str | Saturation = "tanh",
        a: float | None = None,
        checkpoint: str | os.PathLike[str] | None = None,
    ) -> None:
        gymnasium.utils.RecordConstructorArgs.__init__(
            self, saturation=saturation, a=a, checkpoint=checkpoint
        )
        gymnasium.Wrapper.__init__(self, env)
        self.saturation = _install(env, saturation, a, checkpoint)


class VectorSafetyFilter(VectorWrapper):
    """:class:`SafetyFilter` for the vector environments (same arguments)."""

    def __init__(
        self,
        env: VectorEnv[Any, Any, Any],
        saturation: str | Saturation = "tanh",
        a: float | None = None,
        checkpoint: str | os.PathLike[str] | None = None,
    ) -> None:
        super().__init__(env)
        self.saturation = _install(env, saturation, a, checkpoint)
