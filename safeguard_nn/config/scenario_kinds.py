"""The ``scenario`` group as typed data: one dataclass per kind of scenario set.

Each kind holds only its own fields and checks them when it is built (``__post_init__``); it
is registered with Hydra's ConfigStore as ``scenario/<name>_schema`` and every YAML option of
``conf/scenario/`` names its kind first in its defaults, so a key of another kind (e.g.
``scenario.count`` on ``scenario=paper_eval_3_5``) fails when the config is composed.
:mod:`safeguard_nn.assembly.scenario_sets` builds a set by the class of its config.

==================== ================================= =========================================
kind (``name``)      class                             what it is
==================== ================================= =========================================
``paper_train``      :class:`PaperTrainScenario`       the paper's 81 (Fig. 3)
``paper_eval``       :class:`PaperEvalScenario`        the 9 starts at ``speed_mps`` (Figs. 5–6)
``curved_train``     :class:`CurvedTrainScenario`      obstacles on path bends (60)
``file``             :class:`FileScenario`             an encounter file (docs/encounters.md)
``random_encounters`` :class:`RandomEncountersScenario` random encounters (docs/encounters.md)
``mixed_train``      :class:`MixedTrainScenario`       the paper's 81 + a redrawn random batch
``imazu``            :class:`ImazuScenario`            the Imazu cases, scaled (docs/imazu.md)
==================== ================================= =========================================

Every kind may add constant currents (``currents``) or per-iteration random ones
(``randomise_current``), the Otter only (checked with the vehicle by the run config).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

from omegaconf import MISSING

from safeguard_nn.config.checks import choice, integer, kind_of, non_negative, number, positive
from safeguard_nn.config.paths import resolve_conf_path
from safeguard_nn.errors import ConfigError
from safeguard_nn.scenarios.random import MovingDraw

__all__ = [
    "MIX_OBSTACLES_MAX",
    "SCENARIOS",
    "CurrentConfig",
    "CurvedTrainScenario",
    "FileScenario",
    "ImazuScenario",
    "MixedTrainScenario",
    "PaperEvalScenario",
    "PaperTrainScenario",
    "RandomCurrentConfig",
    "RandomDrawScenario",
    "RandomEncountersScenario",
    "ScenarioConfig",
    "scenario_kinds",
]

#: The scenario kinds, by their ``scenario.name``.
SCENARIOS = (
    "paper_train",
    "paper_eval",
    "file",
    "random_encounters",
    "curved_train",
    "mixed_train",
    "imazu",
)
#: Most obstacles per random encounter of ``scenario=mixed_train`` (the compiled loop unrolls
#: the selection up to :data:`~safeguard_nn.guidance.kappa.UNROLL_OBSTACLES`).
MIX_OBSTACLES_MAX = 8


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

    def __post_init__(self) -> None:
        positive(self.max_speed_mps, "scenario.randomise_current.max_speed_mps")


@dataclass
class ScenarioConfig:
    """What every scenario kind has: its name and the currents it may be repeated in."""

    KIND: ClassVar[str] = ""

    name: str = MISSING  # the kind (set by the kind's class; choose it with scenario=NAME)
    # Constant currents (Otter): the set is repeated once per entry (one entry: every scenario).
    currents: list[CurrentConfig] = field(default_factory=list)
    # Training: a new random current per scenario and iteration (null: off).
    randomise_current: RandomCurrentConfig | None = None

    def __post_init__(self) -> None:
        kind_of(self.name, "scenario.name", self.KIND, SCENARIOS, "scenario")
        if self.currents and self.randomise_current is not None:
            raise ConfigError(
                "set either scenario.currents or scenario.randomise_current, not both"
            )
        for i, entry in enumerate(self.currents):
            non_negative(entry.speed_mps, f"scenario.currents[{i}].speed_mps")
            number(entry.direction_deg, f"scenario.currents[{i}].direction_deg")

    @property
    def has_currents(self) -> bool:
        """Whether ``currents`` or ``randomise_current`` is set (the Otter only)."""
        return bool(self.currents) or self.randomise_current is not None


@dataclass
class PaperTrainScenario(ScenarioConfig):
    """``scenario=paper_train``: the paper's training set, 9 starts × 9 surge forces (Fig. 3)."""

    KIND: ClassVar[str] = "paper_train"
    name: str = "paper_train"


@dataclass
class CurvedTrainScenario(ScenarioConfig):
    """``scenario=curved_train``: circles and waypoint bends, the obstacle on the bend."""

    KIND: ClassVar[str] = "curved_train"
    name: str = "curved_train"


@dataclass
class PaperEvalScenario(ScenarioConfig):
    """``scenario=paper_eval_*``: the 9 training starts at one steady surge speed."""

    KIND: ClassVar[str] = "paper_eval"
    name: str = "paper_eval"
    speed_mps: float | None = None  # steady surge speed [m/s], > 0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.speed_mps is None:
            raise ConfigError("scenario=paper_eval needs scenario.speed_mps > 0, got null")
        positive(self.speed_mps, "scenario.speed_mps")


@dataclass
class FileScenario(ScenarioConfig):
    """``scenario=file``: the encounters of a YAML/JSON file (docs/encounters.md)."""

    KIND: ClassVar[str] = "file"
    name: str = "file"
    path: str | None = None  # the encounter file (relative to the working directory or conf/)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.path:
            raise ConfigError(
                "scenario=file needs scenario.path=FILE (a YAML or JSON encounter file)"
            )
        if not resolve_conf_path(str(self.path)).is_file():
            raise ConfigError(f"scenario.path: encounter file not found: {self.path}")


@dataclass
class RandomDrawScenario(ScenarioConfig):
    """The draw of random encounters (docs/encounters.md), shared by two kinds."""

    count: int = 100  # number of random encounters
    seed: int = 0  # RNG seed (mixed_train: seed of the draw schedule)
    current_speed_max: float = 0.0  # max current [m/s] (Otter)
    max_obstacles: int = 2  # 1 .. max obstacles per encounter
    min_gap_m: float = 2.0  # least start-to-boundary distance [m]
    # share of obstacles that move (constant velocity) and their speed range [m/s]
    # (docs/moving_obstacles.md); 0: every obstacle static.
    moving_share: float = 0.0
    moving_speed_mps: list[float] = field(default_factory=lambda: [0.3, 1.5])

    def __post_init__(self) -> None:
        super().__post_init__()
        integer(self.count, "scenario.count", 1)
        non_negative(self.current_speed_max, "scenario.current_speed_max")
        integer(self.max_obstacles, "scenario.max_obstacles", 1)
        non_negative(self.min_gap_m, "scenario.min_gap_m")
        self.moving_draw  # noqa: B018 (its own checks)

    @property
    def moving_draw(self) -> MovingDraw:
        """``moving_share`` and ``moving_speed_mps`` as the draw's parameters."""
        speeds = [number(v, "scenario.moving_speed_mps") for v in self.moving_speed_mps]
        if len(speeds) != 2:
            raise ConfigError(f"scenario.moving_speed_mps must be [lo, hi], got {speeds}")
        share = number(self.moving_share, "scenario.moving_share")
        return MovingDraw(share, (speeds[0], speeds[1]))


@dataclass
class RandomEncountersScenario(RandomDrawScenario):
    """``scenario=random_encounters``: random obstacles, paths, starts and speeds."""

    KIND: ClassVar[str] = "random_encounters"
    name: str = "random_encounters"


@dataclass
class MixedTrainScenario(RandomDrawScenario):
    """``scenario=mixed_train``: the paper's 81 plus ``count`` random encounters, redrawn every
    iteration (docs/training.md)."""

    KIND: ClassVar[str] = "mixed_train"
    name: str = "mixed_train"

    def __post_init__(self) -> None:
        super().__post_init__()
        if int(self.max_obstacles) > MIX_OBSTACLES_MAX:
            raise ConfigError(
                f"scenario.max_obstacles must be <= {MIX_OBSTACLES_MAX} for mixed_train, "
                f"got {self.max_obstacles}"
            )


@dataclass
class ImazuScenario(ScenarioConfig):
    """``scenario=imazu``: the Imazu benchmark's cases scaled to the vehicle (docs/imazu.md)."""

    KIND: ClassVar[str] = "imazu"
    name: str = "imazu"
    path: str | None = None  # a case file in the packaged schema; null: the packaged cases
    cases: list[str] | None = None  # the cases to run (null: all, in file order)
    own_speed_mps: float = 2.0  # the own ship's speed on the vehicle [m/s]
    length_scale: float = 0.01  # model metres per full-scale metre [-]
    target_radius_m: float = 850.0  # each target's safety radius at full scale [m]
    target_course: str = "waypoints"  # targets sail their waypoint leg | course_deg

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.path is not None and not resolve_conf_path(str(self.path)).is_file():
            raise ConfigError(f"scenario.path: Imazu case file not found: {self.path}")
        for key in ("own_speed_mps", "length_scale", "target_radius_m"):
            positive(getattr(self, key), f"scenario.{key}")
        if self.cases is not None and not list(self.cases):
            raise ConfigError("scenario.cases must name at least one case, or be null (all)")
        choice(self.target_course, "scenario.target_course", ("waypoints", "course"))


def scenario_kinds() -> tuple[type[ScenarioConfig], ...]:
    """Every scenario kind's class (registered as ``scenario/<KIND>_schema``)."""
    return (
        PaperTrainScenario,
        PaperEvalScenario,
        FileScenario,
        RandomEncountersScenario,
        CurvedTrainScenario,
        MixedTrainScenario,
        ImazuScenario,
    )
