"""The scenario sets of the ``scenario`` group: the paper's figures, the curved and mixed
training sets, encounter files, random encounters and the Imazu cases, with their currents.
Forces and speeds are related through the configured Otter's steady state
(:func:`safeguard_nn.assembly.otter.speed_maps`). Each kind's class selects its builder;
re-exported by :mod:`safeguard_nn.assembly.build`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import PurePath

import torch
from torch import Tensor

from safeguard_nn.assembly.otter import OtterParts, otter_parts, speed_maps
from safeguard_nn.config.paths import resolve_conf_path
from safeguard_nn.config.scenario_kinds import (
    CurvedTrainScenario,
    FileScenario,
    ImazuScenario,
    MixedTrainScenario,
    PaperEvalScenario,
    PaperTrainScenario,
    RandomDrawScenario,
    RandomEncountersScenario,
)
from safeguard_nn.config.schema import RunConfig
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
    sc, vehicle = cfg.scenario, str(cfg.vehicle.name)
    speed, force = speed_maps(parts)
    if isinstance(sc, PaperTrainScenario):
        return paper_training_set(speed)
    if isinstance(sc, CurvedTrainScenario):
        return curved_training_set(speed)
    if isinstance(sc, PaperEvalScenario):
        assert sc.speed_mps is not None  # PaperEvalScenario
        ev = paper_evaluation_set(float(sc.speed_mps), force)
        reached = speed(ev.surge_force)  # below the asked speed where the force saturates
        return replace(ev, speed=torch.where(reached < ev.speed - 1e-9, reached, ev.speed))
    if isinstance(sc, MixedTrainScenario):
        return mixed_training_set(cfg, 0, parts)
    if isinstance(sc, RandomEncountersScenario):
        return _random_draw(sc, int(sc.seed), vehicle, speed, force)
    if isinstance(sc, ImazuScenario):
        return _imazu_scenarios(sc, vehicle, speed, force)
    if isinstance(sc, FileScenario):
        encounters = load_encounters(str(resolve_conf_path(str(sc.path))))
        name = f"file_{PurePath(str(sc.path)).stem}"
        return encounter_scenario_set(encounters, name, speed, force, vehicle, source=str(sc.path))
    raise TypeError(f"no scenario set of the config kind {type(sc).__name__}")


def imazu_cases(sc: ImazuScenario) -> list[ImazuCase]:
    """The Imazu cases ``scenario=imazu`` reads: ``scenario.path`` (null: the packaged cases)."""
    return load_imazu(None if sc.path is None else resolve_conf_path(str(sc.path)))


def _imazu_scenarios(
    sc: ImazuScenario,
    vehicle: str,
    steady_speed: Callable[[Tensor], Tensor],
    force_for_speed: Callable[[Tensor], Tensor],
) -> ScenarioSet:
    """``scenario=imazu``: the Imazu cases, scaled (docs/imazu.md)."""
    scale = ImazuScale(float(sc.own_speed_mps), float(sc.length_scale), float(sc.target_radius_m))
    names = None if sc.cases is None else [str(c) for c in sc.cases]
    encounters = imazu_encounters(imazu_cases(sc), scale, names, str(sc.target_course))  # type: ignore[arg-type]
    return encounter_scenario_set(
        encounters, "imazu", steady_speed, force_for_speed, vehicle, source=str(sc.path or "imazu")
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
    if not isinstance(sc, MixedTrainScenario):
        raise TypeError(f"the training mix needs scenario=mixed_train, got {sc.name}")
    speed, force = speed_maps(parts or otter_parts(cfg))
    paper = paper_training_set(speed)
    drawn = _random_draw(sc, iteration_seed(int(sc.seed), iteration), vehicle, speed, force)
    name = f"mixed_train_{int(sc.count)}_seed{int(sc.seed)}_it{iteration}"
    return concat_sets([paper, drawn], name, MIX_PIECES, int(sc.max_obstacles))


def _random_draw(
    sc: RandomDrawScenario,
    seed: int,
    vehicle: str,
    steady_speed: Callable[[Tensor], Tensor],
    force_for_speed: Callable[[Tensor], Tensor],
) -> ScenarioSet:
    """``sc.count`` random encounters drawn with ``seed`` (docs/encounters.md)."""
    return random_encounter_set(
        int(sc.count),
        seed,
        float(sc.current_speed_max),
        steady_speed,
        force_for_speed,
        vehicle,
        int(sc.max_obstacles),
        float(sc.min_gap_m),
        sc.moving_draw,
    )


def randomisation(cfg: RunConfig) -> tuple[float, int] | None:
    """``(max_speed_mps, seed)`` of ``scenario.randomise_current``, or None if it is off.
    Its range is checked by :class:`~safeguard_nn.config.scenario_kinds.RandomCurrentConfig`.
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
