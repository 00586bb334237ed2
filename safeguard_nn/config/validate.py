"""Validation of a composed run config and of a built scenario set, before any work starts.

:func:`validate_config` is called once at the start of
:func:`safeguard_nn.training.trainer.train` and :func:`safeguard_nn.evaluation.evaluator.evaluate`
(and by the entry points before they apply ``torch_threads``), before anything expensive is
built; it checks every numeric field of the composed config (guidance, saturation,
sim/solver, scenario, vehicle and its parameters, loss weights, optimiser, logger) and that the
named files exist.
:func:`safeguard_nn.config.scenario_checks.validate_scenarios` checks a built scenario set.

Every problem raises :class:`~safeguard_nn.errors.ConfigError` with a message that names the
field and the value, e.g. ``guidance.lookahead_m must be > 0, got -1.0``; the command-line entry
points print it as one ``ERROR:`` line and exit with status 2 (docs/reliability.md lists every
rule).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from dataclasses import asdict
from typing import Any

from safeguard_nn.common.device import resolve_device
from safeguard_nn.config.composition import resolve_conf_path
from safeguard_nn.config.schema import (
    SATURATIONS,
    VEHICLES,
    EvaluateConfig,
    GuidanceConfig,
    LossConfig,
    OptimConfig,
    RunConfig,
    SaturationConfig,
    ScenarioConfig,
    SimConfig,
    TrainConfig,
    VehicleConfig,
)
from safeguard_nn.errors import CheckpointError, ConfigError
from safeguard_nn.guidance.law import SIDES
from safeguard_nn.saturation.checkpoint import resolve_checkpoint
from safeguard_nn.saturation.laws import FLOORS, INPUTS, OUTPUTS, NeuralSaturation
from safeguard_nn.scenarios.random import MovingDraw
from safeguard_nn.vehicles.otter.actuators import ACTUATORS
from safeguard_nn.vehicles.otter.allocation import ALLOCATIONS
from safeguard_nn.vehicles.otter.parameters import OtterParameters
from safeguard_nn.vehicles.otter.propellers import PropellerParameters, Propellers

log = logging.getLogger(__name__)

#: Most obstacles per random encounter of ``scenario=mixed_train`` (the compiled loop unrolls
#: the selection up to :data:`~safeguard_nn.guidance.kappa.UNROLL_OBSTACLES`).
MIX_OBSTACLES_MAX = 8

__all__ = [
    "otter_parameters",
    "propeller_parameters",
    "solver_methods",
    "validate_config",
]

DTYPES = ("float64", "float32")
SCENARIOS = (
    "paper_train",
    "paper_eval",
    "file",
    "random_encounters",
    "curved_train",
    "mixed_train",
    "imazu",
)
TURN_RATE_UNITS = ("rad_s", "deg_s")
OPTIMIZERS = ("adam",)


def solver_methods() -> tuple[str, ...]:
    """The torchdiffeq method names ``sim.method`` may take (``scipy_solver`` excluded)."""
    from torchdiffeq._impl.odeint import SOLVERS

    return tuple(sorted(m for m in SOLVERS if m != "scipy_solver"))


def _leaves(node: Any, prefix: str) -> Iterator[tuple[str, Any]]:
    """(dotted key, value) of every leaf of a plain container tree (list items as ``key[i]``)."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _leaves(value, f"{prefix}.{key}" if prefix else str(key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from _leaves(value, f"{prefix}[{i}]")
    else:
        yield prefix, node


def _number(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{key} must be a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise ConfigError(f"{key} must be finite, got {value}")
    return x


def _positive(value: Any, key: str) -> float:
    x = _number(value, key)
    if x <= 0:
        raise ConfigError(f"{key} must be > 0, got {value}")
    return x


def _non_negative(value: Any, key: str) -> float:
    x = _number(value, key)
    if x < 0:
        raise ConfigError(f"{key} must be >= 0, got {value}")
    return x


def _integer(value: Any, key: str, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{key} must be an integer, got {value!r}")
    if value < lo:
        raise ConfigError(f"{key} must be >= {lo}, got {value}")
    return int(value)


def _choice(value: Any, key: str, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise ConfigError(f"{key} must be one of {', '.join(allowed)}; got {value!r}")
    return str(value)


def _finite_everywhere(cfg: RunConfig) -> None:
    """No NaN or ±inf in any numeric leaf of the config."""
    for key, value in _leaves(asdict(cfg), ""):
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f"{key} must be finite, got {value}")


def _guidance(g: GuidanceConfig) -> None:
    _positive(g.lookahead_m, "guidance.lookahead_m")
    _non_negative(g.mu, "guidance.mu")
    _non_negative(g.safety_margin_m, "guidance.safety_margin_m")
    tol = _non_negative(g.side_tolerance, "guidance.side_tolerance")
    if tol >= 1:
        raise ConfigError(f"guidance.side_tolerance must be < 1, got {g.side_tolerance}")
    _choice(g.side, "guidance.side", (*SIDES, "sgn"))
    if not 0 <= _number(g.tracking_error_deg, "guidance.tracking_error_deg") < 90:
        raise ConfigError(
            f"guidance.tracking_error_deg must be in [0, 90), got {g.tracking_error_deg}"
        )


def _saturation(s: SaturationConfig) -> None:
    _choice(s.kind, "saturation.kind", SATURATIONS)
    _choice(s.inputs, "saturation.inputs", tuple(INPUTS))
    _choice(s.floor, "saturation.floor", FLOORS)
    _choice(s.output, "saturation.output", OUTPUTS)
    _positive(s.a, "saturation.a")
    _positive(s.a_max, "saturation.a_max")
    if s.a_min_time_s is not None:
        _non_negative(s.a_min_time_s, "saturation.a_min_time_s")
    if len(s.hidden) == 0:
        raise ConfigError("saturation.hidden must list at least one layer width, got []")
    for i, width in enumerate(s.hidden):
        _integer(width, f"saturation.hidden[{i}]", 1)
    try:  # lengths and activation names; a few hundred parameters, no work
        NeuralSaturation(float(s.a_max), tuple(s.hidden), tuple(str(a) for a in s.activations))
    except ValueError as err:
        msg = str(err)
        where = "" if "saturation." in msg else "saturation.activations: "
        raise ConfigError(f"{where}{msg}") from err


def _sim(sim: SimConfig) -> None:
    horizon = _positive(sim.horizon_s, "sim.horizon_s")
    _integer(sim.samples, "sim.samples", 2)
    _choice(sim.method, "sim.method", solver_methods())
    _choice(sim.engine, "sim.engine", ("fused", "torchdiffeq"))
    if sim.step_s is not None:
        step = _positive(sim.step_s, "sim.step_s")
        if step > horizon:
            raise ConfigError(
                f"sim.step_s must not exceed sim.horizon_s = {sim.horizon_s}, got {sim.step_s}"
            )
    _positive(sim.rtol, "sim.rtol")
    _positive(sim.atol, "sim.atol")
    _choice(sim.dtype, "sim.dtype", DTYPES)


def _scenario(sc: ScenarioConfig, vehicle: str) -> None:
    name = _choice(sc.name, "scenario.name", SCENARIOS)
    if name == "paper_eval":
        if sc.speed_mps is None:
            raise ConfigError("scenario=paper_eval needs scenario.speed_mps > 0, got null")
        _positive(sc.speed_mps, "scenario.speed_mps")
    if name in ("random_encounters", "mixed_train"):
        _integer(sc.count, "scenario.count", 1)
        _non_negative(sc.current_speed_max, "scenario.current_speed_max")
        _integer(sc.max_obstacles, "scenario.max_obstacles", 1)
        _non_negative(sc.min_gap_m, "scenario.min_gap_m")
        if name == "mixed_train" and int(sc.max_obstacles) > MIX_OBSTACLES_MAX:
            raise ConfigError(
                f"scenario.max_obstacles must be <= {MIX_OBSTACLES_MAX} for mixed_train, "
                f"got {sc.max_obstacles}"
            )
        speeds = [_number(v, "scenario.moving_speed_mps") for v in sc.moving_speed_mps]
        if len(speeds) != 2:
            raise ConfigError(f"scenario.moving_speed_mps must be [lo, hi], got {speeds}")
        MovingDraw(_number(sc.moving_share, "scenario.moving_share"), (speeds[0], speeds[1]))
    if name == "imazu" and sc.path is not None and not resolve_conf_path(str(sc.path)).is_file():
        raise ConfigError(f"scenario.path: Imazu case file not found: {sc.path}")
    if name == "imazu":
        for key in ("own_speed_mps", "length_scale", "target_radius_m"):
            _positive(getattr(sc, key), f"scenario.{key}")
        if sc.cases is not None and not list(sc.cases):
            raise ConfigError("scenario.cases must name at least one case, or be null (all)")
        _choice(sc.target_course, "scenario.target_course", ("waypoints", "course"))
    if name == "file":
        if not sc.path:
            raise ConfigError(
                "scenario=file needs scenario.path=FILE (a YAML or JSON encounter file)"
            )
        if not resolve_conf_path(str(sc.path)).is_file():
            raise ConfigError(f"scenario.path: encounter file not found: {sc.path}")
    if sc.currents or sc.randomise_current is not None:
        keys = "scenario.currents" if sc.currents else "scenario.randomise_current"
        if vehicle != "otter":
            raise ConfigError(f"{keys} needs vehicle=otter (the unicycle has no current)")
        if sc.currents and sc.randomise_current is not None:
            raise ConfigError(
                "set either scenario.currents or scenario.randomise_current, not both"
            )
    for i, entry in enumerate(sc.currents):
        _non_negative(entry.speed_mps, f"scenario.currents[{i}].speed_mps")
        _number(entry.direction_deg, f"scenario.currents[{i}].direction_deg")
    if sc.randomise_current is not None:
        _positive(sc.randomise_current.max_speed_mps, "scenario.randomise_current.max_speed_mps")


def otter_parameters(v: VehicleConfig) -> OtterParameters:
    """The :class:`OtterParameters` of ``vehicle.parameters`` (overrides of the defaults).

    Raises:
        ConfigError: an unknown field or an invalid value, as ``vehicle.parameters: ...``.
    """
    try:
        return OtterParameters.from_dict({str(k): x for k, x in v.parameters.items()})
    except ValueError as err:
        raise ConfigError(f"vehicle.parameters: {err}") from err


def propeller_parameters(v: VehicleConfig) -> PropellerParameters:
    """The :class:`PropellerParameters` of ``vehicle.propellers`` (ConfigError if invalid)."""
    keys = ("T_n", "k_pos", "k_neg", "n_max", "n_min", "l1", "l2")
    try:
        given = {k: getattr(v.propellers, k) for k in keys}
        return PropellerParameters.from_dict({k: x for k, x in given.items() if x is not None})
    except ValueError as err:
        raise ConfigError(f"vehicle.propellers: {err}") from err


def _vehicle(v: VehicleConfig) -> None:
    _choice(v.name, "vehicle.name", VEHICLES)
    otter = otter_parameters(v)
    _choice(v.actuators, "vehicle.actuators", ACTUATORS)
    if v.actuators == "propellers" and v.name != "otter":
        raise ConfigError(
            "vehicle.actuators=propellers is a model of the Otter (the unicycle: generalized)"
        )
    try:  # the resolved lever arms and limits
        Propellers(otter, propeller_parameters(v))
    except ValueError as err:
        raise ConfigError(f"vehicle.propellers: {err}") from err
    _choice(v.propellers.allocation, "vehicle.propellers.allocation", ALLOCATIONS)
    _non_negative(v.propellers.thrust_blend_newtons, "vehicle.propellers.thrust_blend_newtons")
    ap = v.autopilot
    _positive(ap.omega_n, "vehicle.autopilot.omega_n")
    _positive(ap.zeta, "vehicle.autopilot.zeta")
    _non_negative(ap.munk_gain, "vehicle.autopilot.munk_gain")
    if ap.kp is not None:
        _positive(ap.kp, "vehicle.autopilot.kp")
    for gain in ("ki", "kd"):
        if getattr(ap, gain) is not None:
            _non_negative(getattr(ap, gain), f"vehicle.autopilot.{gain}")
    if ap.u6_max is not None:
        _positive(ap.u6_max, "vehicle.autopilot.u6_max")


def _loss(loss: LossConfig) -> None:
    _choice(loss.kind, "loss.kind", ("paper", "encounter"))
    for weight in ("c1", "c2", "c3", "c_entry", "w_xt", "w_turn", "w_cpa", "d_cpa_m"):
        _non_negative(getattr(loss, weight), f"loss.{weight}")
    for weight in ("w_apparent", "apparent_deg", "apparent_range_m"):
        _non_negative(getattr(loss, weight), f"loss.{weight}")
    _choice(loss.turn_rate_unit, "loss.turn_rate_unit", TURN_RATE_UNITS)


def _optim(optim: OptimConfig) -> None:
    _choice(optim.name, "optim.name", OPTIMIZERS)
    for i, phase in enumerate(optim.phases):
        _positive(phase.lr, f"optim.phases[{i}].lr")
        _integer(phase.iterations, f"optim.phases[{i}].iterations", 0)
    if optim.max_iterations is not None:
        _integer(optim.max_iterations, "optim.max_iterations", 0)
    if optim.grad_clip is not None:
        _positive(optim.grad_clip, "optim.grad_clip")


def _file(value: Any, key: str) -> None:
    if value and not resolve_checkpoint(str(value)).is_file():
        raise CheckpointError(f"{key}={value}: checkpoint not found")


def validate_config(cfg: RunConfig) -> None:
    """Check every value of a composed ``conf/train.yaml`` or ``conf/evaluate.yaml``, typed
    (:func:`safeguard_nn.config.composition.to_typed`).

    Cheap (no scenario is built, nothing is simulated); call it before any work.

    Raises:
        ConfigError: the first invalid value, naming its key and the value.
        CheckpointError: ``resume`` or ``checkpoint`` names a file that does not exist.
    """
    _finite_everywhere(cfg)
    _guidance(cfg.guidance)
    _saturation(cfg.saturation)
    _sim(cfg.sim)
    _scenario(cfg.scenario, str(cfg.vehicle.name))
    _vehicle(cfg.vehicle)
    _loss(cfg.loss)
    _integer(cfg.logger.figure_every, "logger.figure_every", 0)
    if cfg.torch_threads is not None:
        _integer(cfg.torch_threads, "torch_threads", 1)
    try:
        resolve_device(str(cfg.device))
    except ValueError as err:
        raise ConfigError(str(err)) from err
    if isinstance(cfg, TrainConfig):
        _optim(cfg.optim)
    _file(getattr(cfg, "resume", None), "resume")
    _file(getattr(cfg, "checkpoint", None), "checkpoint")
    if isinstance(cfg, EvaluateConfig) and cfg.animate:
        for key in ("animate_max", "animate_stride", "animate_fps", "animate_dpi"):
            _integer(getattr(cfg, key), key, 1)
