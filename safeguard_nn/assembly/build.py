"""Build the package's objects from a typed (validated) run config.

These are the library functions behind ``train.py`` and ``evaluate.py``; tests call them
directly with configs composed from ``conf/``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

import torch
from torch import Tensor, nn

from safeguard_nn.assembly.moving import obstacle_motion
from safeguard_nn.assembly.otter import (
    OtterParts,
    build_actuators,
    build_autopilot,
    otter_initial_state,
    otter_parts,
    otter_setup,
)
from safeguard_nn.assembly.sbmpc import behaviour_table, controller
from safeguard_nn.assembly.scenario_checks import validate_scenarios
from safeguard_nn.assembly.scenario_sets import (
    PAPER_SET_SIZE,
    build_scenarios,
    configure_currents,
    imazu_cases,
    mixed_training_set,
    randomisation,
)
from safeguard_nn.common.device import resolve_device
from safeguard_nn.config.guidance_kinds import SbMpcGuidanceConfig
from safeguard_nn.config.safeguard_kinds import (
    OtterSafeguardConfig,
    PaperSafeguardConfig,
    safeguard_floor,
)
from safeguard_nn.config.schema import (
    EncounterLossConfig,
    NeuralSaturationConfig,
    RunConfig,
    TanhSaturationConfig,
)
from safeguard_nn.config.vehicle_kinds import OtterConfig, UnicycleConfig
from safeguard_nn.errors import ConfigError
from safeguard_nn.guidance.law import GuidanceParameters
from safeguard_nn.guidance.velocity_obstacle import TurnModel
from safeguard_nn.saturation.laws import NeuralSaturation, Saturation, TanhSaturation
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.scoring.encounter import EncounterWeights
from safeguard_nn.scoring.loss import LossWeights
from safeguard_nn.sim.setup import SimulationSetup, fused_engine, on_step_grid
from safeguard_nn.vehicles.unicycle import UnicycleClosedLoop

log = logging.getLogger(__name__)

__all__ = [
    "PAPER_SET_SIZE",
    "ConfigError",
    "OtterParts",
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
    "discrete_step",
    "dtype_of",
    "imazu_cases",
    "mixed_training_set",
    "otter_initial_state",
    "otter_parts",
    "randomisation",
    "tanh_saturation",
    "time_grid",
    "tracking_error",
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


def build_saturation(cfg: RunConfig, parts: OtterParts | None = None) -> Saturation:
    """σ of the ``saturation`` kind (its class); its slope floor from the Otter of ``parts``
    (:func:`a_min_time`)."""
    sat, floor = cfg.saturation, safeguard_floor(cfg.safeguard)
    try:
        if isinstance(sat, TanhSaturationConfig):
            return tanh_saturation(cfg, float(sat.a), parts)
        if isinstance(sat, NeuralSaturationConfig):
            return NeuralSaturation(
                a_max=float(sat.a_max),
                hidden=tuple(int(h) for h in sat.hidden),
                activations=tuple(str(a) for a in sat.activations),
                seed=int(sat.seed),
                a_min_time_s=a_min_time(cfg, parts),
                inputs=str(sat.inputs),
                floor=floor.floor,
                output=floor.output,
                init_a_m=float(sat.init_a_m),
            ).to(dtype_of(cfg))
    except ValueError as err:
        raise ConfigError(str(err)) from err
    raise TypeError(f"no saturation of the config kind {type(sat).__name__}")


def a_min_time(cfg: RunConfig, parts: OtterParts | None = None) -> float:
    """T_a [s] of σ's slope floor (``safeguard.a_min_time_s``; the floor is T_a·U or
    T_a·max(Ḃ, 0) by ``safeguard.floor``; the paper's safeguard: 0).

    null derives it from the closed loop: the Otter's course autopilot lags a course command
    turning at ω by ≈ τ·ω (τ = :attr:`CourseAutopilot.ramp_lag_s`), and σ_φ turns the
    command at most at ≈ U/a_φ, so T_a = τ/ē keeps that lag below
    ē = ``safeguard.tracking_error_deg`` (docs/otter_safety.md). The unicycle follows its
    command without lag: 0. ``parts``: the Otter's autopilot (built from ``cfg`` when None).
    """
    given = safeguard_floor(cfg.safeguard).a_min_time_s
    if given is not None:
        return float(given)
    if not isinstance(cfg.vehicle, OtterConfig):
        return 0.0
    e = tracking_error(cfg)
    if e <= 0:
        raise ConfigError(
            "safeguard.a_min_time_s=null derives the floor from safeguard.tracking_error_deg, "
            "which must then be > 0"
        )
    return (parts or otter_parts(cfg)).autopilot.ramp_lag_s / e


def tanh_saturation(cfg: RunConfig, a: float, parts: OtterParts | None = None) -> TanhSaturation:
    """tanh(B/a) under the configured safeguard (its slope floor: :func:`a_min_time`,
    ``safeguard.floor``)."""
    return TanhSaturation(a, a_min_time(cfg, parts), safeguard_floor(cfg.safeguard).floor)


def tracking_error(cfg: RunConfig) -> float:
    """ē [rad], the course-tracking error the safeguard absorbs on the boundary
    (``safeguard.tracking_error_deg``; the paper's safeguard: 0)."""
    sg = cfg.safeguard
    return (
        math.radians(float(sg.tracking_error_deg)) if isinstance(sg, OtterSafeguardConfig) else 0.0
    )


def build_guidance(cfg: RunConfig) -> GuidanceParameters:
    """Δ, μ and the guidance margin of the ``guidance`` group, κ's side rule of the
    ``safeguard`` (its kind: the Otter's tracking margin and starboard band, else none)."""
    g, sg = cfg.guidance, cfg.safeguard
    band = sg.starboard_band_deg if isinstance(sg, OtterSafeguardConfig) else 0.0
    turn = TurnModel()  # the unicycle's course is its command
    if isinstance(sg, OtterSafeguardConfig):
        turn = TurnModel(
            math.radians(float(sg.turn_rate_deg_s)),
            float(sg.turn_delay_s),
            float(sg.turn_margin_m),
        )
    try:
        return GuidanceParameters(
            float(g.lookahead_m),
            float(g.mu),
            float(g.safety_margin_m),
            float(g.side_tolerance),
            "nominal" if str(sg.side) == "sgn" else str(sg.side),
            tracking_error(cfg),
            math.radians(float(band)),
            # SB-MPC's held behaviour replaces κ's course, filtered or not: not computed
            bool(sg.velocity_obstacle) and not isinstance(g, SbMpcGuidanceConfig),
            turn,
        )
    except ValueError as err:
        raise ConfigError(str(err)) from err


def discrete_step(cfg: RunConfig, moving: bool) -> float | None:
    """The rk4 step h [s] the unicycle's discrete-time margin is sized for, or None (no margin).

    ``safeguard.discrete_guarantee`` enlarges static discs by the margin of docs/safety.md ("The
    guarantee in discrete time"): h is ``sim.step_s`` under rk4 at a fixed step (where the
    proof holds); under any other solver the vehicle's default rk4 step
    (``vehicle.rk4_step_s``), so that the law — and hence a dopri5 reference of the default
    rk4 — does not depend on the solver. Moving discs keep the continuous-time law (logged): the
    proof is for static ones.
    """
    sg = cfg.safeguard
    if not (isinstance(sg, PaperSafeguardConfig) and sg.discrete_guarantee):
        return None
    if moving:
        log.info(
            "safeguard.discrete_guarantee: not applied (moving obstacles); the discrete-time "
            "margin is proved for static discs, the continuous-time law runs"
        )
        return None
    if cfg.sim.method == "rk4" and cfg.sim.step_s is not None:
        return float(cfg.sim.step_s)
    return float(cfg.vehicle.rk4_step_s)


def build_setup(
    cfg: RunConfig,
    scenarios: ScenarioSet | None = None,
    saturation: Saturation | None = None,
    parts: OtterParts | None = None,
) -> SimulationSetup:
    """Closed loop, initial state and solver settings for ``vehicle`` on ``scenario``.

    Everything is built on the host and then moved to ``device`` (:func:`device_of`): the
    closed loop with its saturation (``saturation`` is moved in place), x₀, the output times and
    the scenario set. On a GPU the closed loop runs through torch.compile (``sim.compile``) or
    torchdiffeq; the fused engine is the CPU's (:func:`uses_fused`).

    The scenario set is checked by
    :func:`safeguard_nn.assembly.scenario_checks.validate_scenarios` (empty set, non-finite
    numbers, radii and speeds ≤ 0, starts inside obstacles: ConfigError).

    The Otter's plant, autopilot and actuators are built once (``parts``, float64, else
    :func:`otter_parts`) and serve the scenario set's speeds, the saturation's floor and the
    Otter closed loop (a second copy only in another ``sim.dtype``).
    """
    dtype = dtype_of(cfg)
    parts = parts or otter_parts(cfg)
    sc = (scenarios if scenarios is not None else build_scenarios(cfg, parts)).to(dtype)
    sat = saturation if saturation is not None else build_saturation(cfg, parts)
    guidance = build_guidance(cfg)
    validate_scenarios(sc, str(cfg.vehicle.name), guidance.safety_margin_m)
    system: nn.Module
    velocity, side = obstacle_motion(cfg, sc)
    mpc = controller(cfg)
    if isinstance(cfg.vehicle, UnicycleConfig):
        step = discrete_step(cfg, moving=velocity is not None)
        table = None if mpc is None else behaviour_table(mpc, sc, None)
        uni = UnicycleClosedLoop(
            sc.path, sc.speed, sat, sc.obstacles, guidance, velocity, side, step, table
        )
        steep, overlaps = uni.discrete_claim_failures()
        if steep or overlaps:
            log.warning(
                "safeguard.discrete_guarantee: the discrete-time claim does not cover %d disc(s) "
                "with 3hU >= r and %d overlapping pair(s) of enlarged discs (h = %g s); the "
                "margin acts there without the guarantee (docs/safety.md)",
                steep,
                overlaps,
                step,
            )
        system, x0 = uni, uni.initial_state(sc.start, sc.theta0)
    elif isinstance(cfg.vehicle, OtterConfig):
        own = parts if parts.otter.dtype == dtype else otter_parts(cfg, dtype)
        table = None if mpc is None else behaviour_table(mpc, sc, own)
        system, x0 = otter_setup(own, sc, sat, guidance, velocity, side, table)
    else:
        raise TypeError(f"no closed loop of the vehicle kind {type(cfg.vehicle).__name__}")
    device = device_of(cfg)
    system, x0, sc = system.to(device), x0.to(device), sc.to(device=device)
    step = cfg.sim.step_s
    options = None if step is None else {"step_size": float(step)}
    # the filter searches its grid only where κ's course is blocked (data-dependent): eager
    filtered = guidance.velocity_obstacle and velocity is not None
    if filtered and cfg.sim.compile:
        log.info("the velocity-obstacle filter with moving targets: eager torchdiffeq rk4")
    compile_ = bool(cfg.sim.compile) and not filtered
    fused = None
    if uses_fused(cfg) and mpc is None and not filtered:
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
        rhs=_compiled(system) if compile_ and fused is None and mpc is None else system,
        fused=fused,
        controller=mpc,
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


def build_loss_weights(cfg: RunConfig) -> LossWeights:
    """The loss weights of the ``loss`` kind (``loss=encounter``: the objective's weights in
    :attr:`LossWeights.objective`)."""
    try:
        loss = cfg.loss
        objective = None
        if isinstance(loss, EncounterLossConfig):
            objective = EncounterWeights(
                float(loss.w_xt),
                float(loss.w_turn),
                float(loss.w_cpa),
                float(loss.d_cpa_m),
                float(loss.w_apparent),
                float(loss.apparent_deg),
                float(loss.apparent_range_m),
                float(loss.c_entry),
            )
        return LossWeights(
            float(loss.c1),
            float(loss.c2),
            float(loss.c3),
            str(loss.turn_rate_unit),
            float(loss.c_entry),
            objective,
        )
    except ValueError as err:
        raise ConfigError(str(err)) from err
