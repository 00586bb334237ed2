"""Every config composes; misspelt keys and wrong types fail at compose time."""

from __future__ import annotations

import itertools
from dataclasses import replace

import pytest
from hydra.errors import ConfigCompositionException
from omegaconf.errors import ValidationError

from safeguard_nn.assembly.build import build_saturation, build_scenarios, build_setup
from safeguard_nn.config.replace import replace_path
from safeguard_nn.config.scenario_kinds import CurrentConfig
from safeguard_nn.config.vehicle_kinds import UnicycleConfig
from safeguard_nn.errors import ConfigError
from tests.hydra_config import CONF, SHRINK, compose_config

GROUPS = [
    "vehicle",
    "vehicle/actuators",
    "scenario",
    "saturation",
    "safeguard",
    "guidance",
    "solver",
    "loss",
    "optim",
    "logger",
]


def options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


def test_every_group_has_options() -> None:
    for group in GROUPS:
        assert options(group), f"conf/{group} is empty"


PRIMARY_GROUPS = [("train", g) for g in GROUPS] + [
    ("evaluate", g)
    for g in GROUPS
    if g != "optim"  # evaluate.yaml has no optimiser
]


#: What an option needs to be complete (``scenario=file`` has no file of its own).
NEEDS = {
    ("scenario", "file"): ["scenario.path=conf/encounters/example.yaml"],
    ("safeguard", "unicycle"): ["vehicle=unicycle"],  # its discrete-time margin is the unicycle's
}


#: Options that only evaluate.py takes (train.py refuses them when it composes).
EVALUATE_ONLY = {("guidance", "sbmpc")}  # SB-MPC: a fixed set of behaviours, nothing to learn


@pytest.mark.parametrize(("primary", "group"), PRIMARY_GROUPS)
def test_every_option_composes(primary: str, group: str) -> None:
    key = group
    for option in options(group):
        if primary == "train" and (group, option) in EVALUATE_ONLY:
            with pytest.raises(ConfigError, match="nothing to train"):
                compose_config(primary, [f"{key}={option}"])
            continue
        cfg = compose_config(primary, [f"{key}={option}", *NEEDS.get((group, option), [])])
        assert cfg.sim.method in ("rk4", "dopri5")
        assert cfg.vehicle.name in ("otter", "unicycle")


def test_vehicle_saturation_combinations_build() -> None:
    for vehicle, sat in itertools.product(options("vehicle"), options("saturation")):
        cfg = compose_config("train", [f"vehicle={vehicle}", f"saturation={sat}", *SHRINK])
        setup = build_setup(cfg)
        assert setup.x0.shape[0] == 81
        assert type(build_saturation(cfg)).__name__.lower().startswith(sat)


def test_paper_training_set_composes_to_81_scenarios() -> None:
    sc = build_scenarios(compose_config("train"))
    assert len(sc) == 81
    assert sorted({round(float(f)) for f in sc.surge_force}) == list(range(100, 301, 25))


@pytest.mark.parametrize(
    "override",
    ["loss.c22=1.0", "saturation.amax=3", "sim.horizon=10", "guidance.lookahead=3", "sed=1"],
)
def test_misspelt_key_fails_at_compose_time(override: str) -> None:
    with pytest.raises(ConfigCompositionException) as info:
        compose_config("train", [override])
    assert override.split("=")[0].split(".")[-1] in str(info.value.__cause__ or info.value)


@pytest.mark.parametrize("override", ["loss.c1=abc", "sim.samples=many", "sim.adjoint=maybe"])
def test_wrong_type_fails_at_compose_time(override: str) -> None:
    with pytest.raises((ConfigCompositionException, ValidationError)):
        compose_config("train", [override])


def test_unknown_group_option_fails() -> None:
    with pytest.raises(ConfigCompositionException, match="vehicle"):
        compose_config("train", ["vehicle=submarine"])


# --- configuration as typed data: one class per kind (issue 29) ------------------------------

#: The class each YAML option of a group with kinds is composed as (from the kind its name
#: says, docs/configuration.md), and the tag field of the kind.
KIND_CLASSES = {
    "scenario": (
        "name",
        {
            "paper_train": "PaperTrainScenario",
            "paper_eval": "PaperEvalScenario",
            "curved_train": "CurvedTrainScenario",
            "file": "FileScenario",
            "random_encounters": "RandomEncountersScenario",
            "mixed_train": "MixedTrainScenario",
            "imazu": "ImazuScenario",
        },
    ),
    "vehicle": ("name", {"otter": "OtterConfig", "unicycle": "UnicycleConfig"}),
    "vehicle/actuators": (
        "kind",
        {"generalized": "GeneralizedActuatorsConfig", "propellers": "PropellerActuatorsConfig"},
    ),
    "saturation": ("kind", {"tanh": "TanhSaturationConfig", "neural": "NeuralSaturationConfig"}),
    "safeguard": ("kind", {"paper": "PaperSafeguardConfig", "otter": "OtterSafeguardConfig"}),
    "loss": ("kind", {"paper": "LossConfig", "encounter": "EncounterLossConfig"}),
}


@pytest.mark.parametrize("group", sorted(KIND_CLASSES))
def test_every_option_is_composed_as_its_kinds_class(group: str) -> None:
    tag, classes = KIND_CLASSES[group]
    for option in options(group):
        cfg = compose_config("evaluate", [f"{group}={option}", *NEEDS.get((group, option), [])])
        node: object = cfg
        for part in group.split("/"):
            node = getattr(node, part)
        assert type(node).__name__ == classes[getattr(node, tag)], (group, option)


@pytest.mark.parametrize(
    "overrides",
    [
        ["scenario=paper_eval_3_5", "scenario.count=3"],  # random encounters' key
        ["scenario=paper_train", "scenario.cases=[imazu01]"],  # Imazu's
        ["scenario=random_encounters", "scenario.speed_mps=2.0"],  # paper_eval's
        ["saturation=tanh", "saturation.hidden=[4]"],  # the network's
        ["saturation=neural", "saturation.a=2.0"],  # the tanh's
        ["vehicle=unicycle", "vehicle/actuators=propellers"],  # the Otter's
        ["vehicle.actuators.T_n=0.2"],  # the propellers' (generalised forces by default)
        ["vehicle.actuators=propellers"],  # a kind is chosen as a group: vehicle/actuators=
        ["safeguard=paper", "safeguard.floor=approach"],  # the Otter safeguard's
        ["safeguard=otter", "safeguard.discrete_guarantee=true"],  # the paper safeguard's
        ["guidance.side=course"],  # the side rule is the safeguard's (issue 29)
        ["vehicle=unicycle", "+vehicle.parameters.m_payload=40"],
        ["loss=paper", "loss.w_cpa=1.0"],  # the objective's
    ],
    ids=lambda o: " ".join(o),
)
def test_a_key_of_another_kind_cannot_be_written(overrides: list[str]) -> None:
    """Refused by Hydra when it composes; a key added with ``+`` by :func:`to_typed`."""
    with pytest.raises((ConfigCompositionException, ConfigError), match=r"\w"):
        compose_config("train", overrides)


def test_propeller_keys_compose_with_the_propellers() -> None:
    """The propellers' keys are their kind's: with ``vehicle/actuators=propellers`` they
    compose (and reach the parameters); under generalised forces they do not exist (above)."""
    cfg = compose_config("train", ["vehicle/actuators=propellers", "vehicle.actuators.T_n=0.2"])
    assert cfg.vehicle.actuators.propeller_parameters().T_n == 0.2


def test_a_kinds_tag_names_its_class() -> None:
    """The tag of a kind cannot describe another kind; the message says how to choose one."""
    with pytest.raises(ConfigError, match=r"scenario\.name=file does not fit .*scenario=file"):
        compose_config("train", ["scenario.name=file"])
    with pytest.raises(ConfigError, match=r"loss\.kind=encounter does not fit .*loss=encounter"):
        compose_config("train", ["loss=paper", "loss.kind=encounter"])
    with pytest.raises(ConfigError, match=r"does not fit .*vehicle/actuators=propellers"):
        compose_config("train", ["vehicle.actuators.kind=propellers"])
    with pytest.raises(ConfigError, match=r"safeguard\.kind=paper does not fit .*safeguard=paper"):
        compose_config("train", ["safeguard.kind=paper"])


def test_a_variant_is_checked_when_it_is_made() -> None:
    """``dataclasses.replace`` (the studies' variants) runs the same checks as composition."""
    cfg = compose_config("evaluate", ["scenario=paper_eval_3_5"])
    with pytest.raises(ConfigError, match=r"scenario\.speed_mps must be > 0, got -1"):
        replace_path(cfg, "scenario.speed_mps", -1.0)
    with pytest.raises(ConfigError, match=r"currents needs vehicle=otter"):
        replace(
            cfg,
            vehicle=UnicycleConfig(),
            scenario=replace_path(cfg, "scenario.currents", [CurrentConfig(0.5, 90.0)]).scenario,
        )
