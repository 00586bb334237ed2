"""Every config composes; misspelt keys and wrong types fail at compose time."""

from __future__ import annotations

import itertools

import pytest
from hydra.errors import ConfigCompositionException
from omegaconf.errors import ValidationError

from safeguard_nn.config.build import build_saturation, build_scenarios, build_setup
from tests.hydra_config import CONF, SHRINK, compose_config

GROUPS = ["vehicle", "scenario", "saturation", "guidance", "solver", "loss", "optim", "logger"]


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


@pytest.mark.parametrize(("primary", "group"), PRIMARY_GROUPS)
def test_every_option_composes(primary: str, group: str) -> None:
    key = group
    for option in options(group):
        cfg = compose_config(primary, [f"{key}={option}"])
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
