"""Build the package's objects from a typed (validated) run config.

These are the library functions behind ``train.py`` and ``evaluate.py``; tests call them
directly with configs composed from ``conf/``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import PurePath

import torch
from torch import Tensor, nn

from safeguard_nn.common.device import resolve_device
from safeguard_nn.config.composition import resolve_conf_path
from safeguard_nn.config.moving import moving_draw, obstacle_motion
from safeguard_nn.config.otter import (
    build_actuators,
    build_autopilot,
    otter_initial_state,
    otter_model,
    otter_setup,
    speed_maps,
)
from safeguard_nn.config.scenario_checks import validate_scenarios
from safeguard_nn.config.schema import SATURATIONS, VEHICLES, RunConfig, ScenarioConfig
from safeguard_nn.errors import ConfigError
from safeguard_nn.guidance.law import GuidanceParameters
from safeguard_nn.saturation.laws import NeuralSaturation, Saturation, TanhSaturation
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
from safeguard_nn.scoring.loss import LossWeights
from safeguard_nn.sim.setup import SimulationSetup, fused_engine, on_step_grid
from safeguard_nn.vehicles.unicycle import UnicycleClosedLoop

#: Scenarios of the paper's training set (Fig. 3), the fixed part of ``scenario=mixed_train``.
PAPER_SET_SIZE = 81

__all__ = [
    "PAPER_SET_SIZE",
    "ConfigError",
    "SimulationSetup",
    "a_min_time",
    "build_actuators",
    "build_autopilot",
    "build_guidance",
    "build_loss_weights",
    "build_saturation",
    "build_scenarios",
    "build_setup",
    "configure_currents",
    "device_of",
    "dtype_of",
    "imazu_cases",
    "mixed_training_set",
    "otter_initial_state",
    "randomisation",
    "tanh_saturation",
    "time_grid",
]


def dtype_of(cfg: RunConfig) -> torch.dtype:
    """The simulation dtype of ``sim.dtype``."""
    return torch.float64 if str(cfg.sim.dtype) == "float64" else torch.float32


def device_of(cfg: RunConfig) -> torch.device:
    """The simulation device of ``device`` (``auto``: CUDA if available, else the CPU)."""
    try:
        return resolve_device(str(cfg.device))
    except ValueError as err:
        raise ConfigError(str(err)) from err


def time_grid(cfg: RunConfig) -> Tensor:
    """The N output times on [0, T] of ``sim.horizon_s`` and ``sim.samples`` [s]."""
    return torch.linspace(0.0, float(cfg.sim.horizon_s), int(cfg.sim.samples), dtype=dtype_of(cfg))


def build_saturation(cfg: RunConfig) -> Saturation:
    """σ from the ``saturation`` group (invalid values raise :class:`ConfigError`)."""
    sat = cfg.saturation
    try:
        if sat.kind == "tanh":
            return tanh_saturation(cfg, float(sat.a))
        if sat.kind == "neural":
            return NeuralSaturation(
                a_max=float(sat.a_max),
                hidden=tuple(int(h) for h in sat.hidden),
                activations=tuple(str(a) for a in sat.activations),
                seed=int(sat.seed),
                a_min_time_s=a_min_time(cfg),
                inputs=str(sat.inputs),
            ).to(dtype_of(cfg))
    except ValueError as err:
        raise ConfigError(str(err)) from err
    raise ConfigError(f"saturation.kind must be one of {SATURATIONS}, got {sat.kind!r}")


def a_min_time(cfg: RunConfig) -> float:
    """T_a [s] of σ_φ's floor a_φ ≥ T_a·U (``saturation.a_min_time_s``).

    null derives it from the closed loop: the Otter's course autopilot lags a course command
    turning at ω by ≈ τ·ω (τ = :attr:`CourseAutopilot.ramp_lag_s`), and σ_φ turns the
    command at most at ≈ U/a_φ, so T_a = τ/ē keeps that lag below
    ē = ``guidance.tracking_error_deg`` (docs/otter_safety.md). The unicycle follows its
    command without lag: 0.
    """
    given = cfg.saturation.a_min_time_s
    if given is not None:
        return float(given)
    if cfg.vehicle.name != "otter":
        return 0.0
    e = math.radians(float(cfg.guidance.tracking_error_deg))
    if e <= 0:
        raise ConfigError(
            "saturation.a_min_time_s=null derives the floor from guidance.tracking_error_deg, "
            "which must then be > 0"
        )
    return build_autopilot(cfg, otter_model(cfg, torch.float64)).ramp_lag_s / e


def tanh_saturation(cfg: RunConfig, a: float) -> TanhSaturation:
    """tanh(B/a) under the configured safeguard (its speed floor :func:`a_min_time`)."""
    return TanhSaturation(a, a_min_time(cfg))


def build_guidance(cfg: RunConfig) -> GuidanceParameters:
    """Δ, μ and the guidance margin from the ``guidance`` group."""
    g = cfg.guidance
    try:
        return GuidanceParameters(
            float(g.lookahead_m),
            float(g.mu),
            float(g.safety_margin_m),
            float(g.side_tolerance),
            "nominal" if str(g.side) == "sgn" else str(g.side),
            math.radians(float(g.tracking_error_deg)),
        )
    except ValueError as err:
        raise ConfigError(str(err)) from err


def build_scenarios(cfg: RunConfig) -> ScenarioSet:
    """The scenario set of the ``scenario`` group (for either vehicle).

    ``paper_train``, ``paper_eval`` (at ``scenario.speed_mps``), ``file`` (an encounter file at
    ``scenario.path``, see docs/encounters.md) or ``random_encounters`` (``scenario.count``,
    ``scenario.seed``, ``scenario.current_speed_max``). Forces and speeds are related through
    the configured Otter's steady state (also for the unicycle, so that both vehicles see the
    same speeds on the same set). ``curved_train``: obstacles on path bends
    (:mod:`safeguard_nn.scenarios.curved`). Then ``scenario.currents`` /
    ``scenario.randomise_current`` (:func:`configure_currents`).
    """
    return configure_currents(cfg, _base_scenarios(cfg))


def _base_scenarios(cfg: RunConfig) -> ScenarioSet:
    """:func:`build_scenarios` before ``scenario.currents`` / ``scenario.randomise_current``."""
    sc = cfg.scenario
    speed, force = speed_maps(cfg, otter_model(cfg, torch.float64))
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
        return mixed_training_set(cfg, 0)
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
        encounters, name, steady_speed, force_for_speed, vehicle, source=str(sc.path or "imazu")
    )


def mixed_training_set(cfg: RunConfig, iteration: int) -> ScenarioSet:
    """``scenario=mixed_train`` at training iteration ``iteration``.

    The paper's 81 and ``scenario.count`` random encounters drawn with
    :func:`~safeguard_nn.scenarios.mixed.iteration_seed`, padded to fixed shapes
    (:mod:`safeguard_nn.scenarios.mixed`).
    """
    sc, vehicle = cfg.scenario, str(cfg.vehicle.name)
    speed, force = speed_maps(cfg, otter_model(cfg, torch.float64))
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


def build_setup(
    cfg: RunConfig, scenarios: ScenarioSet | None = None, saturation: Saturation | None = None
) -> SimulationSetup:
    """Closed loop, initial state and solver settings for ``vehicle`` on ``scenario``.

    Everything is built on the host and then moved to ``device`` (:func:`device_of`): the
    closed loop with its saturation (``saturation`` is moved in place), x₀, the output times and
    the scenario set. On a GPU the closed loop runs through torch.compile (``sim.compile``) or
    torchdiffeq; the fused engine is the CPU's (:func:`uses_fused`).

    The scenario set is checked by
    :func:`safeguard_nn.config.scenario_checks.validate_scenarios` (empty set, non-finite
    numbers, radii and speeds ≤ 0, starts inside obstacles: ConfigError).
    """
    dtype = dtype_of(cfg)
    sc = (scenarios if scenarios is not None else build_scenarios(cfg)).to(dtype)
    sat = saturation if saturation is not None else build_saturation(cfg)
    guidance = build_guidance(cfg)
    validate_scenarios(sc, str(cfg.vehicle.name), guidance.safety_margin_m)
    name = cfg.vehicle.name
    system: nn.Module
    velocity, side = obstacle_motion(cfg, sc)
    if name == "unicycle":
        uni = UnicycleClosedLoop(sc.path, sc.speed, sat, sc.obstacles, guidance, velocity, side)
        system, x0 = uni, uni.initial_state(sc.start, sc.theta0)
    elif name == "otter":
        system, x0 = otter_setup(cfg, sc, sat, guidance, dtype, velocity, side)
    else:
        raise ConfigError(f"vehicle.name must be one of {VEHICLES}, got {name!r}")
    device = device_of(cfg)
    system, x0, sc = system.to(device), x0.to(device), sc.to(device=device)
    step = cfg.sim.step_s
    options = None if step is None else {"step_size": float(step)}
    compile_ = bool(cfg.sim.compile)
    fused = None
    if uses_fused(cfg):
        assert step is not None  # uses_fused
        fused = fused_engine(system, float(step))
    return SimulationSetup(
        system=system,
        x0=x0,
        t=time_grid(cfg).to(device),
        scenarios=sc,
        saturation=sat,
        method=str(cfg.sim.method),
        options=options,
        rtol=float(cfg.sim.rtol),
        atol=float(cfg.sim.atol),
        adjoint=bool(cfg.sim.adjoint),
        rhs=_compiled(system) if compile_ and fused is None else system,
        fused=fused,
    )


def uses_fused(cfg: RunConfig) -> bool:
    """Whether ``sim`` selects the fused integrator (:mod:`safeguard_nn.sim._fused.rk4`).

    ``sim.engine=fused`` applies to ``sim.method=rk4`` with a fixed step, ``sim.adjoint=false``,
    ``sim.compile=true``, output times on the step grid and ``device`` the CPU (its stages are
    C++ compiled for the CPU); otherwise torchdiffeq runs (torch.compile'd with
    ``sim.compile=true``).
    """
    sim = cfg.sim
    if str(sim.engine) != "fused" or str(sim.method) != "rk4":
        return False
    if device_of(cfg).type != "cpu":
        return False
    if not bool(sim.compile):
        return False
    if sim.step_s is None or bool(sim.adjoint):
        return False
    return on_step_grid(time_grid(cfg), float(sim.step_s))  # the solver's own rule


def _compiled(system: nn.Module) -> Callable[[Tensor, Tensor], Tensor]:
    """``torch.compile`` of the closed loop's ``forward(t, x)`` (fixed shapes, one graph).

    The compiled function is an ``nn.Module`` sharing the parameters of ``system``, so gradients
    flow to the same network; the first call compiles (about a minute on 2 cores, cached on
    disk by PyTorch Inductor for later runs).
    """
    compiled = torch.compile(system, dynamic=False)
    return compiled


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


def build_loss_weights(cfg: RunConfig) -> LossWeights:
    """The loss weights of the ``loss`` group."""
    try:
        return LossWeights(
            float(cfg.loss.c1),
            float(cfg.loss.c2),
            float(cfg.loss.c3),
            str(cfg.loss.turn_rate_unit),
            float(cfg.loss.c_entry),
        )
    except ValueError as err:
        raise ConfigError(str(err)) from err
