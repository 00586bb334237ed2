"""The scenario sets of the ``scenario`` group: the paper's figures, the curved and mixed
training sets, encounter files, random encounters and the Imazu cases, with their currents.
Forces and speeds are related through the configured Otter's steady state
(:func:`safeguard_nn.config.otter.speed_maps`). Re-exported by :mod:`safeguard_nn.config.build`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import PurePath

import torch
from torch import Tensor

from safeguard_nn.config.composition import resolve_conf_path
from safeguard_nn.config.moving import moving_draw
from safeguard_nn.config.otter import OtterParts, otter_parts, speed_maps
from safeguard_nn.config.schema import RunConfig, ScenarioConfig
from safeguard_nn.errors import ConfigError
from safeguard_nn.scenarios.currents import (
    configured_currents,
    random_currents,
    with_currents,
)
from safeguard_nn.scenarios.curved import curved_training_set
from safeguard_nn.scenarios.encounter_set import encounter_scenario_set
from safeguard_nn.scenarios.files import load_encounters
from safeguard_nn.scenarios.imazu import ImazuCase, ImazuScale, imazu_encounters, load_imazu
from safeguard_nn.scenarios.mixed import MIX_PIECES, concat_sets, iteration_seed
from safeguard_nn.scenarios.random import random_encounter_set
from safeguard_nn.scenarios.sets import ScenarioSet, paper_evaluation_set, paper_training_set

#: Scenarios of the paper's training set (Fig. 3), the fixed part of ``scenario=mixed_train``.
PAPER_SET_SIZE = 81

__all__ = [
    "PAPER_SET_SIZE",
    "build_scenarios",
    "configure_currents",
    "imazu_cases",
    "mixed_training_set",
    "randomisation",
]


def build_scenarios(cfg: RunConfig, parts: OtterParts | None = None) -> ScenarioSet:
    """The scenario set of the ``scenario`` group (for either vehicle).

    ``paper_train``, ``paper_eval`` (at ``scenario.speed_mps``), ``file`` (an encounter file at
    ``scenario.path``, see docs/encounters.md) or ``random_encounters`` (``scenario.count``,
    ``scenario.seed``, ``scenario.current_speed_max``). Forces and speeds are related through
    the configured Otter's steady state (also for the unicycle, so that both vehicles see the
    same speeds on the same set). ``curved_train``: obstacles on path bends
    (:mod:`safeguard_nn.scenarios.curved`). Then ``scenario.currents`` /
    ``scenario.randomise_current`` (:func:`configure_currents`). ``parts``: the float64 Otter
    of the speed maps (built from ``cfg`` when None).
    """
    return configure_currents(cfg, _base_scenarios(cfg, parts or otter_parts(cfg)))


def _base_scenarios(cfg: RunConfig, parts: OtterParts) -> ScenarioSet:
    """:func:`build_scenarios` before ``scenario.currents`` / ``scenario.randomise_current``."""
    sc = cfg.scenario
    speed, force = speed_maps(parts)
    if sc.name == "paper_train":
        return paper_training_set(speed)
    if sc.name == "curved_train":
        return curved_training_set(speed)
    if sc.name == "paper_eval":
        assert sc.speed_mps is not None  # validate_config
        ev = paper_evaluation_set(float(sc.speed_mps), force)
        reached = speed(ev.surge_force)  # below the asked speed where the force saturates
        return replace(ev, speed=torch.where(reached < ev.speed - 1e-9, reached, ev.speed))
    if sc.name == "mixed_train":
        return mixed_training_set(cfg, 0, parts)
    if sc.name in ("file", "random_encounters", "imazu"):
        return _encounter_scenarios(cfg, speed, force)
    raise ConfigError(f"unknown scenario.name {sc.name!r} (validate_config lists the names)")


def imazu_cases(sc: ScenarioConfig) -> list[ImazuCase]:
    """The Imazu cases ``scenario=imazu`` reads: ``scenario.path`` (null: the packaged cases)."""
    return load_imazu(None if sc.path is None else resolve_conf_path(str(sc.path)))


def _encounter_scenarios(
    cfg: RunConfig,
    steady_speed: Callable[[Tensor], Tensor],
    force_for_speed: Callable[[Tensor], Tensor],
) -> ScenarioSet:
    """``scenario=file`` (an encounter file), ``scenario=random_encounters`` or
    ``scenario=imazu`` (the Imazu cases, scaled: docs/imazu.md)."""
    sc, vehicle = cfg.scenario, str(cfg.vehicle.name)
    if sc.name == "imazu":
        cases = imazu_cases(sc)
        scale = ImazuScale(
            float(sc.own_speed_mps), float(sc.length_scale), float(sc.target_radius_m)
        )
        names = None if sc.cases is None else [str(c) for c in sc.cases]
        encounters = imazu_encounters(cases, scale, names, str(sc.target_course))  # type: ignore[arg-type]
        return encounter_scenario_set(
            encounters,
            "imazu",
            steady_speed,
            force_for_speed,
            vehicle,
            source=str(sc.path or "imazu"),
        )
    if sc.name == "random_encounters":
        return random_encounter_set(
            int(sc.count),
            int(sc.seed),
            float(sc.current_speed_max),
            steady_speed,
            force_for_speed,
            vehicle,
            int(sc.max_obstacles),
            float(sc.min_gap_m),
            moving_draw(cfg),
        )
    if not sc.path:  # validate_config says the same before any work
        raise ConfigError("scenario=file needs scenario.path=FILE (a YAML or JSON encounter file)")
    encounters = load_encounters(str(resolve_conf_path(str(sc.path))))
    name = f"file_{PurePath(str(sc.path)).stem}"
    return encounter_scenario_set(
        encounters, name, steady_speed, force_for_speed, vehicle, source=str(sc.path)
    )


def mixed_training_set(
    cfg: RunConfig, iteration: int, parts: OtterParts | None = None
) -> ScenarioSet:
    """``scenario=mixed_train`` at training iteration ``iteration``.

    The paper's 81 and ``scenario.count`` random encounters drawn with
    :func:`~safeguard_nn.scenarios.mixed.iteration_seed`, padded to fixed shapes
    (:mod:`safeguard_nn.scenarios.mixed`).
    """
    sc, vehicle = cfg.scenario, str(cfg.vehicle.name)
    speed, force = speed_maps(parts or otter_parts(cfg))
    paper = paper_training_set(speed)
    drawn = random_encounter_set(
        int(sc.count),
        iteration_seed(int(sc.seed), iteration),
        float(sc.current_speed_max),
        speed,
        force,
        vehicle,
        int(sc.max_obstacles),
        float(sc.min_gap_m),
        moving_draw(cfg),
    )
    name = f"mixed_train_{int(sc.count)}_seed{int(sc.seed)}_it{iteration}"
    return concat_sets([paper, drawn], name, MIX_PIECES, int(sc.max_obstacles))


def randomisation(cfg: RunConfig) -> tuple[float, int] | None:
    """``(max_speed_mps, seed)`` of ``scenario.randomise_current``, or None if it is off.
    Its range is checked by :func:`~safeguard_nn.config.validate.validate_config`.
    """
    rnd = cfg.scenario.randomise_current
    if rnd is None:
        return None
    return float(rnd.max_speed_mps), int(rnd.seed)


def configure_currents(cfg: RunConfig, sc: ScenarioSet) -> ScenarioSet:
    """Apply ``scenario.currents`` (tiling) or ``scenario.randomise_current`` to a built set.

    With ``randomise_current`` the set's currents are the draw of iteration 0 (what
    ``evaluate.py`` simulates); :func:`safeguard_nn.training.trainer.train` redraws them every
    iteration.

    Raises:
        ConfigError: a set that already has its own currents (an encounter file with
            currents, random encounters with ``current_speed_max`` > 0).
    """
    entries = list(cfg.scenario.currents or [])
    rnd = randomisation(cfg)
    if not entries and rnd is None:
        return sc
    keys = "scenario.currents" if entries else "scenario.randomise_current"
    if bool((sc.current != 0).any()):
        raise ConfigError(f"{keys}: the scenario set {sc.name!r} already has its own currents")
    if entries:
        try:
            return with_currents(sc, configured_currents(entries))
        except ValueError as err:
            raise ConfigError(str(err)) from err
    assert rnd is not None
    current = random_currents(len(sc), rnd[0], rnd[1], 0, sc.current.dtype)
    return replace(sc, name=f"{sc.name}_random_current", current=current)
