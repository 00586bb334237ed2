"""The encounters an environment draws from, built by the package's own config machinery.

:func:`build_world` composes the packaged ``conf/train.yaml`` (Hydra, exactly as ``train.py`` /
``evaluate.py`` do) with the vehicle, the scenario selection and any further overrides, then
calls :func:`~safeguard_nn.assembly.build.build_scenarios` and
:func:`~safeguard_nn.assembly.build.build_setup`: every vehicle, scenario and guidance option of
the package is available to the environments. The result, a :class:`World`, holds the pool of
M encounters (their closed loop and initial states), the reference σ, the guidance parameters,
the loss weights and the integration settings; the batched core
(:mod:`safeguard_nn.gym.core`) draws its episodes from it.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import torch
from hydra.errors import ConfigCompositionException
from torch import Tensor, nn

from safeguard_nn.assembly.build import (
    build_guidance,
    build_loss_weights,
    build_saturation,
    build_setup,
    dtype_of,
    otter_parts,
)
from safeguard_nn.config.composition import compose, to_typed
from safeguard_nn.config.schema import RunConfig
from safeguard_nn.config.vehicle_kinds import VEHICLES
from safeguard_nn.errors import ConfigError
from safeguard_nn.guidance.law import GuidanceParameters
from safeguard_nn.saturation.laws import Saturation
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.scoring.loss import LossWeights

__all__ = ["ENCOUNTER_SUFFIXES", "World", "build_world", "world_overrides"]

log = logging.getLogger(__name__)

#: File suffixes that make a ``scenario`` string an encounter file (docs/encounters.md).
ENCOUNTER_SUFFIXES = (".yaml", ".yml", ".json")


@dataclass(frozen=True)
class World:
    """M encounters and everything an environment needs to simulate them.

    Attributes:
        cfg: the composed, typed and validated run config.
        vehicle: ``"unicycle"`` or ``"otter"``.
        scenarios: the M encounters (in ``cfg.sim.dtype``).
        loop: the package's closed loop over all M encounters (its σ is :attr:`saturation`).
        x0: (M, n) initial closed-loop states.
        saturation: the reference σ of the config's ``saturation`` group (the reward's 𝒩 and the
            safety filter's default).
        guidance: Δ, μ, the guidance margin, the side rule and the tracking error ē.
        weights: the loss weights (25)–(27).
        step_s: the rk4 step h [s].
        horizon_s: the episode horizon T [s] (``sim.horizon_s``).
    """

    cfg: RunConfig
    vehicle: str
    scenarios: ScenarioSet
    loop: nn.Module
    x0: Tensor
    saturation: Saturation
    guidance: GuidanceParameters
    weights: LossWeights
    step_s: float
    horizon_s: float

    @property
    def size(self) -> int:
        """Number of encounters M."""
        return len(self.scenarios)

    @property
    def dtype(self) -> torch.dtype:
        """The simulation dtype."""
        return self.x0.dtype

    @property
    def device(self) -> torch.device:
        """The simulation device."""
        return self.x0.device


def _quoted(value: str) -> str:
    """A string value for a Hydra override, quoted (paths may hold ``=`` or spaces)."""
    if "'" in value:
        raise ConfigError(f"a scenario path may not contain a single quote: {value!r}")
    return f"'{value}'"


def world_overrides(
    vehicle: str,
    scenario: str | os.PathLike[str] | None,
    count: int | None,
    seed: int | None,
    overrides: Sequence[str],
) -> list[str]:
    """The Hydra overrides of ``conf/train.yaml`` for an environment.

    Order: ``vehicle=…``, ``saturation=tanh`` (the reference σ, overridable), the scenario
    (``scenario=NAME``, or ``scenario=file scenario.path=…`` for an encounter file), its
    ``count`` / ``seed``, the caller's ``overrides``, and last ``sim.compile=false`` (the
    environments integrate in eager torch; nothing is compiled).
    """
    out = [f"vehicle={vehicle}", "saturation=tanh"]
    if scenario is not None:
        text = os.fspath(scenario)
        if Path(text).suffix.lower() in ENCOUNTER_SUFFIXES or Path(text).is_file():
            out += ["scenario=file", f"scenario.path={_quoted(text)}"]
        else:
            out.append(f"scenario={text}")
    if count is not None:
        out.append(f"scenario.count={int(count)}")
    if seed is not None:
        out.append(f"scenario.seed={int(seed)}")
    return [*out, *overrides, "sim.compile=false"]


def build_world(
    vehicle: str,
    scenario: str | os.PathLike[str] | ScenarioSet = "random_encounters",
    count: int | None = None,
    seed: int | None = None,
    overrides: Sequence[str] = (),
) -> World:
    """Compose the config and build the pool of encounters.

    Args:
        vehicle: ``"unicycle"`` or ``"otter"``.
        scenario: a scenario group of ``conf/scenario`` (``"random_encounters"``,
            ``"paper_train"``, ``"paper_eval_3_5"``, ``"curved_train"``, ``"imazu"``, …), a path
            to an encounter file (``.yaml``/``.json``, docs/encounters.md), or a
            :class:`~safeguard_nn.scenarios.sets.ScenarioSet` (used as it is).
        count: ``scenario.count`` (random encounters), None: the config's (100).
        seed: ``scenario.seed`` (random encounters), None: the config's (0).
        overrides: further Hydra overrides of ``conf/train.yaml``, e.g. ``"sim.horizon_s=30"``,
            ``"saturation.a=5"``, ``"guidance.safety_margin_m=1"``,
            ``"scenario.moving_share=0.5"``.

    Raises:
        ConfigError: an invalid value (the message names the key), or a vehicle other than the
            two.
    """
    if vehicle not in VEHICLES:
        raise ConfigError(f"vehicle must be one of {sorted(VEHICLES)}, got {vehicle!r}")
    given: ScenarioSet | None = None
    name: str | os.PathLike[str] | None = None
    if isinstance(scenario, ScenarioSet):
        given = scenario
    else:
        name = scenario
    ov = world_overrides(vehicle, name, count, seed, overrides)
    try:
        cfg = to_typed(compose("train", ov))
    except ConfigCompositionException as err:  # e.g. count/seed on a set without a draw
        raise ConfigError(f"the environment's config {ov}: {err}") from err
    parts = otter_parts(cfg)
    setup = build_setup(cfg, given, build_saturation(cfg, parts), parts)
    step = cfg.sim.step_s
    step_s = float(step) if step is not None else float(cfg.vehicle.rk4_step_s)
    log.info(
        "encounter world: %s on %d encounters of %s, rk4 step %.3g s, horizon %.3g s",
        vehicle,
        len(setup.scenarios),
        setup.scenarios.name,
        step_s,
        float(cfg.sim.horizon_s),
    )
    with torch.no_grad():
        x0 = setup.x0.detach().to(dtype_of(cfg))
    return World(
        cfg=cfg,
        vehicle=vehicle,
        scenarios=setup.scenarios,
        loop=setup.system,
        x0=x0,
        saturation=setup.saturation,
        guidance=build_guidance(cfg),
        weights=build_loss_weights(cfg),
        step_s=step_s,
        horizon_s=float(cfg.sim.horizon_s),
    )
