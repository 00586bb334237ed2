"""Structured-config schemas (Hydra ConfigStore) for ``train.py`` and ``evaluate.py``.

Every YAML file under ``conf/`` is validated against these dataclasses when the config is
composed: a misspelt key or a value of the wrong type fails at compose time with Hydra's message
naming the key. Value ranges (e.g. Δ > 0) are checked by
:func:`safeguard_nn.config.validate.validate_config` before any work starts (docs/reliability.md).
See ``docs/configuration.md`` for every key.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf

__all__ = [
    "SATURATIONS",
    "VEHICLES",
    "AutopilotConfig",
    "CurrentConfig",
    "EvaluateConfig",
    "GuidanceConfig",
    "LoggerConfig",
    "LossConfig",
    "OptimConfig",
    "PhaseConfig",
    "PropellerConfig",
    "RandomCurrentConfig",
    "RunConfig",
    "SaturationConfig",
    "ScenarioConfig",
    "SimConfig",
    "TrainConfig",
    "VehicleConfig",
    "register_configs",
]

#: The ``vehicle.name`` values.
VEHICLES = ("otter", "unicycle")
#: The ``saturation.kind`` values.
SATURATIONS = ("tanh", "neural")


@dataclass
class AutopilotConfig:
    """Course autopilot (Otter only); null values keep the tuned defaults of
    :class:`safeguard_nn.vehicles.otter.autopilot.CourseAutopilot`."""

    omega_n: float = 3.0  # pole-placement natural frequency [rad/s] (used when kp/ki/kd null)
    zeta: float = 1.0  # pole-placement relative damping [-]
    munk_gain: float = 1.0  # fraction of the Munk yaw moment cancelled [-]
    kp: float | None = None  # proportional gain [N·m/rad]
    ki: float | None = None  # integral gain [N·m/(rad·s)]
    kd: float | None = None  # derivative gain on the yaw rate [N·m·s/rad]
    u6_max: float | None = None  # yaw-moment limit [N·m]


@dataclass
class PropellerConfig:
    """``vehicle.actuators=propellers`` (Otter): the two propellers and the allocation
    (docs/propellers.md); defaults = Fossen's ``otter.py``."""

    # null: Fossen's values (PropellerParameters): 0.1 s, 0.01108 and 0.006445 N·s²/rad²
    T_n: float | None = None  # shaft-speed time constant [s]
    k_pos: float | None = None  # forward thrust coefficient, T = k_pos n|n| [N·s²/rad²]
    k_neg: float | None = None  # reverse thrust coefficient [N·s²/rad²]
    n_max: float | None = None  # [rad/s]; null: √(½ bollard_pull_fwd g / k_pos) = 103.9
    n_min: float | None = None  # [rad/s]; null: −√(½ bollard_pull_rev g / k_neg) = −101.7
    l1: float | None = None  # port propeller's body y [m]; null: −pontoon_y
    l2: float | None = None  # starboard propeller's body y [m]; null: +pontoon_y
    allocation: str = "yaw_first"  # yaw_first | surge_first | pvs
    thrust_blend_newtons: float = 1.0  # ε of the smooth √ near zero thrust [N] (0: exact)


@dataclass
class VehicleConfig:
    """``vehicle=otter`` (6-DOF Otter USV, eq. 23) or ``vehicle=unicycle`` (eq. 1)."""

    name: str = "otter"
    # Overrides of OtterParameters fields, e.g. {m_payload: 40.0} (Otter only).
    parameters: dict[str, Any] = field(default_factory=dict)
    autopilot: AutopilotConfig = field(default_factory=AutopilotConfig)
    # How (u₁, u₆) reach the hull (Otter): generalized (τ applied directly, the paper's) or
    # propellers (allocation + shaft dynamics + thrust limits, ``propellers``).
    actuators: str = "generalized"
    propellers: PropellerConfig = field(default_factory=PropellerConfig)
    # The vehicle's default fixed step [s] (``solver=rk4`` reads it as sim.step_s): small
    # enough that the rk4 error stays below ENTRY_TOLERANCE_M (docs/safety.md).
    rk4_step_s: float = 0.1


@dataclass
class CurrentConfig:
    """One constant ocean current: speed [m/s] flowing *towards* ``direction_deg`` [°]."""

    speed_mps: float = 0.0
    direction_deg: float = 0.0


@dataclass
class RandomCurrentConfig:
    """Per-iteration random currents (training): speed U(0, max), direction U(−180°, 180°)."""

    max_speed_mps: float = 0.5  # [m/s], > 0
    seed: int = 0  # draws are a function of (seed, iteration)


@dataclass
class ScenarioConfig:
    """Which scenario set to simulate (``scenario=...``)."""

    # paper_train | paper_eval | file | random_encounters | curved_train | mixed_train
    name: str = "paper_train"
    speed_mps: float | None = None  # paper_eval: steady surge speed [m/s]
    path: str | None = None  # file: YAML/JSON encounter file
    count: int = 100  # random_encounters, mixed_train: number of random encounters
    seed: int = 0  # random_encounters: RNG seed; mixed_train: seed of the draw schedule
    current_speed_max: float = 0.0  # random_encounters, mixed_train: max current [m/s] (Otter)
    max_obstacles: int = 2  # random_encounters, mixed_train: 1 .. max obstacles per encounter
    min_gap_m: float = 2.0  # random_encounters, mixed_train: least start-to-boundary distance
    # random_encounters, mixed_train: share of obstacles that move (constant velocity) and
    # their speed range [m/s] (docs/moving_obstacles.md); 0: every obstacle static.
    moving_share: float = 0.0
    moving_speed_mps: list[float] = field(default_factory=lambda: [0.3, 1.5])
    # imazu: the cases (null: all), the own ship's speed on the vehicle, the length scale and
    # the targets' safety radius at full scale (docs/imazu.md)
    cases: list[str] | None = None
    own_speed_mps: float = 2.0
    length_scale: float = 0.01
    target_radius_m: float = 850.0
    target_course: str = "waypoints"  # imazu: targets sail their waypoint leg | course_deg
    # Constant currents (Otter): the set is repeated once per entry (one entry: every scenario).
    currents: list[CurrentConfig] = field(default_factory=list)
    # Training: a new random current per scenario and iteration (null: off).
    randomise_current: RandomCurrentConfig | None = None


@dataclass
class SaturationConfig:
    """``saturation=tanh`` (eq. 20) or ``saturation=neural`` (eq. 21)."""

    kind: str = "neural"  # tanh | neural
    a: float = 3.0  # tanh slope parameter a [m]
    a_max: float = 10.0  # neural: upper bound of a_φ [m]
    # rate T_a [s] of the slope floor (saturation.floor); 0: the paper's; null: derived from the
    # autopilot and guidance.tracking_error_deg (CourseAutopilot.ramp_lag_s / ē)
    a_min_time_s: float | None = 0.0
    seed: int = 0  # neural: weight initialisation seed
    hidden: list[int] = field(default_factory=lambda: [30, 30, 10])
    activations: list[str] = field(default_factory=lambda: ["swish", "swish", "logcosh"])
    # neural: paper (B, z_o body, nu1, nu2: 5 inputs) | moving (+ the obstacle's relative
    # velocity in the frame of z_o: 7 inputs), docs/moving_obstacles.md
    inputs: str = "paper"
    # the slope floor a_lo(y): speed (T_a·U, issue 17) | approach (T_a·max(Bdot, 0), at least
    # 0.3 m), docs/otter_safety.md
    floor: str = "speed"
    # neural: algebraic (gradient decays only algebraically) | logistic (the paper's, clamped)
    output: str = "logistic"
    init_a_m: float = 2.0  # neural, algebraic: about a_phi - a_lo of a fresh network [m]


@dataclass
class GuidanceConfig:
    """LOS guidance, eqs. (5)–(9), and the guidance-only obstacle margin."""

    lookahead_m: float = 20.0  # Δ [m]
    mu: float = 0.5  # μ [1/s]
    safety_margin_m: float = 0.0  # added to obstacle radii for guidance only [m]
    side_tolerance: float = 1e-4  # tie band of the evasion side in kappa, eq. (14) [-]
    # evasion side from: nominal (alias sgn; the paper, sgn of kappa_bar) | course | colreg
    side: str = "nominal"
    tracking_error_deg: float = 0.0  # course-error bound the margin is sized for [deg]


@dataclass
class SimConfig:
    """ODE solution: horizon T, N output samples, torchdiffeq method (``solver=...``)."""

    horizon_s: float = 90.0  # T [s]
    samples: int = 901  # N evenly spaced output points on [0, T]
    method: str = "rk4"  # any torchdiffeq method
    step_s: float | None = 0.1  # fixed-step methods: step [s]
    rtol: float = 1e-6  # adaptive methods
    atol: float = 1e-8  # adaptive methods
    adjoint: bool = False  # odeint_adjoint instead of backprop through the solver
    compile: bool = True  # compile f: AOTInductor (engine=fused) or torch.compile (torchdiffeq)
    engine: str = "fused"  # fused (rk4 + AOT-compiled stages, docs/benchmarks.md) | torchdiffeq
    dtype: str = "float64"  # float64 | float32


@dataclass
class LossConfig:
    """Loss (25)–(27) weights; ``turn_rate_unit`` is the unit of ω in (27). ``kind``: what
    training minimises, ``paper`` (25)–(28) or ``encounter`` (safeguard_nn.scoring.encounter,
    whose weights follow; c1–c3 then only score the paper's loss beside it)."""

    kind: str = "paper"  # paper | encounter
    c1: float = 1.0
    c2: float = 0.3046
    c3: float = 10.0
    turn_rate_unit: str = "deg_s"  # rad_s | deg_s
    c_entry: float = 10000.0  # squared penetration depth into obstacles [1/m²]; 0 = paper
    w_xt: float = 1.0  # encounter: integral of cross-track² [1/(m² s)]
    w_turn: float = 0.1  # encounter: integral of turn rate² (deg/s) [1/((deg/s)² s)]
    w_cpa: float = 100.0  # encounter: squared shortfall of the CPA below d_cpa_m [1/m²]
    d_cpa_m: float = 2.0  # encounter: passing distance [m] (one Otter hull length)
    w_apparent: float = 1.0  # encounter: squared shortfall of the course change [1/deg²]
    apparent_deg: float = 20.0  # encounter: smallest readily apparent course change [deg]
    apparent_range_m: float = 10.0  # encounter: clearance within which it is measured [m]


@dataclass
class PhaseConfig:
    """One phase of the learning-rate schedule."""

    lr: float = 0.05
    iterations: int = 30


@dataclass
class OptimConfig:
    """Adam, full batch; the schedule is a list of phases (paper: 0.05 × 30, then 0.01 × 100)."""

    name: str = "adam"
    phases: list[PhaseConfig] = field(
        default_factory=lambda: [PhaseConfig(0.05, 30), PhaseConfig(0.01, 100)]
    )
    max_iterations: int | None = None  # caps the total number of iterations
    grad_clip: float | None = None  # max gradient norm (None: no clipping)


@dataclass
class LoggerConfig:
    """TensorBoard and console output."""

    tensorboard: bool = True
    figure_every: int = 10  # write trajectory and σ-surface figures every k iterations
    progress: bool = True  # progress bar on stderr


@dataclass
class RunConfig:
    """What ``train.py`` and ``evaluate.py`` share: the closed loop, its scenarios and the loss."""

    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    saturation: SaturationConfig = field(default_factory=SaturationConfig)
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    seed: int = 0
    torch_threads: int | None = None  # intra-op threads (null: torch's default), docs/sweeps.md
    device: str = "cpu"  # cpu | cuda | cuda:N | auto (docs/scaling.md)


@dataclass
class TrainConfig(RunConfig):
    """Primary config of ``train.py``."""

    optim: OptimConfig = field(default_factory=OptimConfig)
    resume: str | None = None  # path of a checkpoint to continue from


@dataclass
class EvaluateConfig(RunConfig):
    """Primary config of ``evaluate.py``."""

    checkpoint: str | None = None  # trained model; null: use `saturation` as configured
    animate: bool = False  # write animation.gif (+ .mp4 with ffmpeg), docs/animation.md
    animate_max: int = 4  # at most this many encounters (the first ones), one subplot each
    animate_stride: int = 5  # one frame every k output samples (and the last sample)
    animate_fps: int = 10  # frames per second
    animate_dpi: int = 80  # resolution [dots per inch] of the 4 in × 4 in subplots


def _rank_suffix() -> str:
    """``""`` in a plain run and on rank 0 of ``torchrun``, ``_rankN`` on rank N > 0 (its
    ``RANK``): every process of a multi-process training keeps its own log file."""
    rank = os.environ.get("RANK", "0")
    return "" if rank in ("", "0") else f"_rank{rank}"


def register_configs() -> None:
    """Register the primary schemas with Hydra's ConfigStore (idempotent).

    They are stored as ``train_schema`` and ``evaluate_schema``; ``conf/train.yaml`` and
    ``conf/evaluate.yaml`` list them first in their defaults, so every group option merged into
    them (vehicle, scenario, saturation, guidance, solver → ``sim``, loss, optim, logger) is
    validated against the typed schema.
    """
    if not OmegaConf.has_resolver("rank_suffix"):  # torchrun: train_rank1.log, ... (scaling.md)
        OmegaConf.register_new_resolver("rank_suffix", _rank_suffix)
    cs = ConfigStore.instance()
    cs.store(name="train_schema", node=TrainConfig)
    cs.store(name="evaluate_schema", node=EvaluateConfig)
