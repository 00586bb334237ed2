"""Structured-config schemas (Hydra ConfigStore) for ``train.py`` and ``evaluate.py``.

The run config is typed data: one dataclass per group, and for the groups with kinds one class
per kind, each holding only its own fields — scenarios (:mod:`safeguard_nn.config.scenario_kinds`),
vehicles and their actuators (:mod:`safeguard_nn.config.vehicle_kinds`), safeguards
(:mod:`safeguard_nn.config.safeguard_kinds`), saturations (:class:`TanhSaturationConfig`,
:class:`NeuralSaturationConfig`) and losses (:class:`LossConfig`, :class:`EncounterLossConfig`).
Every YAML option under ``conf/`` names its kind's schema first in its defaults, so a misspelt
key, a key of another kind or a value of the wrong type fails when the config is composed, with
Hydra's message naming the key. Each class checks its value ranges when it is built
(``__post_init__``, :mod:`safeguard_nn.config.checks`): the one conversion
:func:`~safeguard_nn.config.composition.to_typed` is the one check, and a variant made with
:func:`dataclasses.replace` is checked again. See ``docs/configuration.md`` for every key.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import ClassVar

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, OmegaConf

from safeguard_nn.common.device import resolve_device
from safeguard_nn.config.checks import (
    choice,
    integer,
    kind_of,
    non_negative,
    positive,
    solver_methods,
)
from safeguard_nn.config.guidance_kinds import GuidanceConfig, SbMpcGuidanceConfig
from safeguard_nn.config.safeguard_kinds import (
    PaperSafeguardConfig,
    SafeguardConfig,
    safeguard_kinds,
)
from safeguard_nn.config.scenario_kinds import ScenarioConfig, scenario_kinds
from safeguard_nn.config.vehicle_kinds import (
    ActuatorsConfig,
    OtterConfig,
    UnicycleConfig,
    VehicleConfig,
    actuator_kinds,
)
from safeguard_nn.errors import CheckpointError, ConfigError
from safeguard_nn.saturation.checkpoint import resolve_checkpoint
from safeguard_nn.saturation.laws import INPUTS, NeuralSaturation

__all__ = [
    "LOSSES",
    "SATURATIONS",
    "EncounterLossConfig",
    "EvaluateConfig",
    "GuidanceConfig",
    "LoggerConfig",
    "LossConfig",
    "NeuralSaturationConfig",
    "OptimConfig",
    "PhaseConfig",
    "RunConfig",
    "SaturationConfig",
    "SimConfig",
    "TanhSaturationConfig",
    "TrainConfig",
    "register_configs",
]

#: The ``saturation.kind`` values.
SATURATIONS = ("tanh", "neural")
#: The ``loss.kind`` values.
LOSSES = ("paper", "encounter")


@dataclass
class SaturationConfig:
    """What every saturation has: its kind (the slope floor under it is the safeguard's,
    :mod:`safeguard_nn.config.safeguard_kinds`)."""

    KIND: ClassVar[str] = ""

    kind: str = MISSING  # the kind (choose it with saturation=NAME)

    def __post_init__(self) -> None:
        kind_of(self.kind, "saturation.kind", self.KIND, SATURATIONS, "saturation")


@dataclass
class TanhSaturationConfig(SaturationConfig):
    """``saturation=tanh``: σ = tanh(B/a), eq. (20)."""

    KIND: ClassVar[str] = "tanh"
    kind: str = "tanh"
    a: float = 3.0  # slope parameter a [m]

    def __post_init__(self) -> None:
        super().__post_init__()
        positive(self.a, "saturation.a")


@dataclass
class NeuralSaturationConfig(SaturationConfig):
    """``saturation=neural``: σ_φ = tanh(B/a_φ(B, y)), eq. (21), the network of section 4.3."""

    KIND: ClassVar[str] = "neural"
    kind: str = "neural"
    a_max: float = 10.0  # upper bound of a_φ [m]
    seed: int = 0  # weight initialisation seed
    hidden: list[int] = field(default_factory=lambda: [30, 30, 10])
    activations: list[str] = field(default_factory=lambda: ["swish", "swish", "logcosh"])
    # paper (B, z_o body, nu1, nu2: 5 inputs) | moving (+ the obstacle's relative velocity in
    # the frame of z_o: 7 inputs), docs/moving_obstacles.md
    inputs: str = "paper"
    init_a_m: float = 2.0  # algebraic: about a_phi - a_lo of a fresh network [m]

    def __post_init__(self) -> None:
        super().__post_init__()
        choice(self.inputs, "saturation.inputs", tuple(INPUTS))
        positive(self.a_max, "saturation.a_max")
        if len(self.hidden) == 0:
            raise ConfigError("saturation.hidden must list at least one layer width, got []")
        for i, width in enumerate(self.hidden):
            integer(width, f"saturation.hidden[{i}]", 1)
        try:  # lengths and activation names; a few hundred parameters, no work
            NeuralSaturation(
                float(self.a_max), tuple(self.hidden), tuple(str(a) for a in self.activations)
            )
        except ValueError as err:
            msg = str(err)
            where = "" if "saturation." in msg else "saturation.activations: "
            raise ConfigError(f"{where}{msg}") from err
        positive(self.init_a_m, "saturation.init_a_m")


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

    def __post_init__(self) -> None:
        horizon = positive(self.horizon_s, "sim.horizon_s")
        integer(self.samples, "sim.samples", 2)
        choice(self.method, "sim.method", solver_methods())
        choice(self.engine, "sim.engine", ("fused", "torchdiffeq"))
        if self.step_s is not None and positive(self.step_s, "sim.step_s") > horizon:
            raise ConfigError(
                f"sim.step_s must not exceed sim.horizon_s = {self.horizon_s}, got {self.step_s}"
            )
        positive(self.rtol, "sim.rtol")
        positive(self.atol, "sim.atol")
        choice(self.dtype, "sim.dtype", ("float64", "float32"))


@dataclass
class LossConfig:
    """``loss=paper``: the loss (25)–(28); ``turn_rate_unit`` is the unit of ω in (27).

    These defaults are the package's (``conf/loss/paper.yaml`` selects them;
    ``loss=paper_literal`` sets the paper's literal values)."""

    KIND: ClassVar[str] = "paper"

    kind: str = "paper"  # the kind (choose it with loss=NAME)
    c1: float = 1.0
    c2: float = 0.3046
    c3: float = 10.0
    turn_rate_unit: str = "deg_s"  # rad_s | deg_s
    c_entry: float = 10000.0  # squared penetration depth into obstacles [1/m²]; 0 = paper

    def __post_init__(self) -> None:
        kind_of(self.kind, "loss.kind", self.KIND, LOSSES, "loss")
        for weight in ("c1", "c2", "c3", "c_entry"):
            non_negative(getattr(self, weight), f"loss.{weight}")
        choice(self.turn_rate_unit, "loss.turn_rate_unit", ("rad_s", "deg_s"))


@dataclass
class EncounterLossConfig(LossConfig):
    """``loss=encounter``: training minimises the whole-encounter objective
    (:mod:`safeguard_nn.scoring.encounter`), whose weights follow; c1–c3 then only score the
    paper's loss beside it."""

    KIND: ClassVar[str] = "encounter"
    kind: str = "encounter"
    w_xt: float = 1.0  # integral of cross-track² [1/(m² s)]
    w_turn: float = 0.1  # integral of turn rate² (deg/s) [1/((deg/s)² s)]
    w_cpa: float = 100.0  # squared shortfall of the CPA below d_cpa_m [1/m²]
    d_cpa_m: float = 2.0  # passing distance [m] (one Otter hull length)
    w_apparent: float = 1.0  # squared shortfall of the course change [1/deg²]
    apparent_deg: float = 20.0  # smallest readily apparent course change [deg]
    apparent_range_m: float = 10.0  # clearance within which it is measured [m]

    def __post_init__(self) -> None:
        super().__post_init__()
        for weight in ("w_xt", "w_turn", "w_cpa", "d_cpa_m", "w_apparent", "apparent_deg"):
            non_negative(getattr(self, weight), f"loss.{weight}")
        non_negative(self.apparent_range_m, "loss.apparent_range_m")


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

    def __post_init__(self) -> None:
        choice(self.name, "optim.name", ("adam",))
        for i, phase in enumerate(self.phases):
            positive(phase.lr, f"optim.phases[{i}].lr")
            integer(phase.iterations, f"optim.phases[{i}].iterations", 0)
        if self.max_iterations is not None:
            integer(self.max_iterations, "optim.max_iterations", 0)
        if self.grad_clip is not None:
            positive(self.grad_clip, "optim.grad_clip")


@dataclass
class LoggerConfig:
    """TensorBoard and console output."""

    tensorboard: bool = True
    figure_every: int = 10  # write trajectory and σ-surface figures every k iterations
    progress: bool = True  # progress bar on stderr

    def __post_init__(self) -> None:
        integer(self.figure_every, "logger.figure_every", 0)


@dataclass
class RunConfig:
    """What ``train.py`` and ``evaluate.py`` share: the closed loop, its scenarios and the loss.

    The groups with kinds (vehicle, scenario, saturation, safeguard, loss) have no default
    here: the primary YAML selects one option of each, whose schema fixes the class.
    """

    vehicle: VehicleConfig = MISSING
    scenario: ScenarioConfig = MISSING
    saturation: SaturationConfig = MISSING
    safeguard: SafeguardConfig = MISSING
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    loss: LossConfig = MISSING
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    seed: int = 0
    torch_threads: int | None = None  # intra-op threads (null: torch's default), docs/sweeps.md
    device: str = "cpu"  # cpu | cuda | cuda:N | auto (docs/scaling.md)

    def __post_init__(self) -> None:
        """The rules between groups (each group checked its own fields when it was built)."""
        if self.scenario.has_currents and not isinstance(self.vehicle, OtterConfig):
            keys = "scenario.currents" if self.scenario.currents else "scenario.randomise_current"
            raise ConfigError(f"{keys} needs vehicle=otter (the unicycle has no current)")
        sg = self.safeguard
        discrete = isinstance(sg, PaperSafeguardConfig) and sg.discrete_guarantee
        if discrete and not isinstance(self.vehicle, UnicycleConfig):
            raise ConfigError("safeguard.discrete_guarantee is the unicycle's (vehicle=unicycle)")
        if self.torch_threads is not None:
            integer(self.torch_threads, "torch_threads", 1)
        try:
            resolve_device(str(self.device))
        except ValueError as err:
            raise ConfigError(str(err)) from err


def _checkpoint_file(value: str | None, key: str) -> None:
    if value and not resolve_checkpoint(str(value)).is_file():
        raise CheckpointError(f"{key}={value}: checkpoint not found")


@dataclass
class TrainConfig(RunConfig):
    """Primary config of ``train.py``."""

    optim: OptimConfig = field(default_factory=OptimConfig)
    resume: str | None = None  # path of a checkpoint to continue from

    def __post_init__(self) -> None:
        super().__post_init__()
        _checkpoint_file(self.resume, "resume")
        if isinstance(self.guidance, SbMpcGuidanceConfig):
            raise ConfigError(
                "guidance=sbmpc has nothing to train (a fixed set of behaviours); evaluate it "
                "with evaluate.py guidance=sbmpc"
            )


@dataclass
class EvaluateConfig(RunConfig):
    """Primary config of ``evaluate.py``."""

    checkpoint: str | None = None  # trained model; null: use `saturation` as configured
    animate: bool = False  # write animation.gif (+ .mp4 with ffmpeg), docs/animation.md
    animate_max: int = 4  # at most this many encounters (the first ones), one subplot each
    animate_stride: int = 5  # one frame every k output samples (and the last sample)
    animate_fps: int = 10  # frames per second
    animate_dpi: int = 80  # resolution [dots per inch] of the 4 in × 4 in subplots

    def __post_init__(self) -> None:
        super().__post_init__()
        _checkpoint_file(self.checkpoint, "checkpoint")
        if self.animate:
            for key in ("animate_max", "animate_stride", "animate_fps", "animate_dpi"):
                integer(getattr(self, key), key, 1)


def _rank_suffix() -> str:
    """``""`` in a plain run and on rank 0 of ``torchrun``, ``_rankN`` on rank N > 0 (its
    ``RANK``): every process of a multi-process training keeps its own log file."""
    rank = os.environ.get("RANK", "0")
    return "" if rank in ("", "0") else f"_rank{rank}"


_Kind = (
    ScenarioConfig
    | VehicleConfig
    | ActuatorsConfig
    | SaturationConfig
    | SafeguardConfig
    | LossConfig
    | GuidanceConfig
)


def register_configs() -> None:
    """Register the schemas with Hydra's ConfigStore (idempotent).

    The primary schemas are ``train_schema`` and ``evaluate_schema`` (``conf/train.yaml`` and
    ``conf/evaluate.yaml`` list them first in their defaults); each kind's class is
    ``<group>/<kind>_schema`` (e.g. ``scenario/file_schema``), which the group's YAML options
    list first in theirs, so every option merged into the run config is checked against its
    kind's fields.
    """
    if not OmegaConf.has_resolver("rank_suffix"):  # torchrun: train_rank1.log, ... (scaling.md)
        OmegaConf.register_new_resolver("rank_suffix", _rank_suffix)
    cs = ConfigStore.instance()
    cs.store(name="train_schema", node=TrainConfig)
    cs.store(name="evaluate_schema", node=EvaluateConfig)
    kinds: dict[str, tuple[type[_Kind], ...]] = {
        "scenario": scenario_kinds(),
        "vehicle": (OtterConfig, UnicycleConfig),
        "vehicle/actuators": actuator_kinds(),
        "saturation": (TanhSaturationConfig, NeuralSaturationConfig),
        "safeguard": safeguard_kinds(),
        "loss": (LossConfig, EncounterLossConfig),
        "guidance": (GuidanceConfig, SbMpcGuidanceConfig),
    }
    for group, classes in kinds.items():
        for cls in classes:
            cs.store(group=group, name=f"{cls.KIND}_schema", node=cls)
